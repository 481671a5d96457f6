#!/usr/bin/env bash
# Every measurement of docs/results/families.md, then the page itself.
# Usage: bash scripts/families_report.sh [PART...]   (default: all parts, in order)
#   served   the served default of each kind at each size: the model the service
#            picks for a maze of that size (the smallest grid that holds it; at
#            one grid a model trained on the families first), K = 1
#   nonsquare  the same on the non-square shapes (5x44 48x17 24x48 31x40: the 48 models)
#   small    non-square shapes the 8, 16 and 32 nets plan (5x8 8x6 7x8; 5x14 16x9 12x16; 9x30 32x17 20x32)
#   mix      flow-48-mix (served by name) at every size, K = 1
#            (flow-16-soup, served by name, is in served and small)
#   table1   the served soups on the first 1,000 mazes of Table 1's eval split (250 at 8)
#   best8    verified best-of-8 of the served flow nets (at 48 flow-48-all, which plans the mazes below 48x48)
#   large    the 64 net (flow-64-all, served by name) on 64x64, 96x96 and
#            128x128 mazes, the served 48 nets on 64x64 and 96x96, the Table-1 48 net on 96x96 and 128x128
#            (past 64 a report: the service runs a maze larger than every grid on its largest net)
#   mazedataset  the served defaults on the maze-dataset package's generators (another
#            implementation; needs the package beside the project: MD_PYTHON, see the script)
#   figure   a few plans per family (docs/results/families_plans.png)
#   page     docs/results/families.md from the JSON files (PAGE_NOTE: a note under its title)
# N (default 30) mazes per cell, N_NS (default 20) on the non-square shapes,
# N8 (default 10) for best-of-8; THREADS (default 1) torch threads per process.
# A served default measured in a file of its own (one that was replaced after the
# others were measured) gets N_DEF (default 50) and N_DEF_NS (default 30) mazes: of
# two rows of one cell the page keeps the one of more mazes (training.family_report).
# The served flow defaults: the weight soups flow-8-soup and flow-48-soup at 8 and 48, and
# flow-16-all and flow-32-all (trained on mixtures with Table 1's mazes) at 16 and 32; at 48,
# flow-48-all plans the mazes smaller than 48x48 (card "serves": "padded"). The Table-1 nets
# flow-8 ... flow-48 are measured beside them, and so is flow-16-soup (by name).
set -eu
N=${N:-30}; N_NS=${N_NS:-20}; N8=${N8:-10}; T=${THREADS:-1}; N_DEF=${N_DEF:-50}; N_DEF_NS=${N_DEF_NS:-30}
out=docs/results
fe() { python -m training.family_eval --threads "$T" --families table1 random open dfs kruskal prim wilson braid \
  percolation rooms caves blocks "$@"; }
parts=${*:-served nonsquare small mix table1 best8 large mazedataset figure page}
for part in $parts; do
  case $part in
    served)
      fe --models flow-8-soup flow-8 cnn-8 diff-8 --shapes 8 --n "$N" --out $out/families_served_8
      fe --models flow-16-all flow-16-soup flow-16 cnn-16 diff-16 --shapes 16 --n "$N" --out $out/families_served_16
      fe --models flow-16-all --shapes 16 --n "$N_DEF" --out $out/families_served_16_all
      fe --models flow-32 cnn-32 diff-32 --shapes 32 --n "$N" --out $out/families_served_32
      fe --models flow-32-all --shapes 32 --n "$N_DEF" --out $out/families_served_32_all
      fe --models flow-48 cnn-48 diff-48 --shapes 48 --n "$N" --out $out/families_served_48
      fe --models flow-48-soup --shapes 48 --n "$N_DEF" --out $out/families_served_48_soup
      fe --models flow-48-all --shapes 48 --n "$N_DEF" --out $out/families_served_48_all ;;
    nonsquare)
      fe --models flow-48 cnn-48 diff-48 --shapes nonsquare --n "$N_NS" --out $out/families_served_nonsquare
      fe --models flow-48-soup --shapes nonsquare --n "$N_NS" --out $out/families_served_nonsquare_soup
      fe --models flow-48-all --shapes nonsquare --n "$N_DEF_NS" --out $out/families_served_nonsquare_all ;;
    small)
      fe --models flow-8-soup flow-8 --shapes 5x8 8x6 7x8 --n "$N_NS" --out $out/families_served_small_8
      fe --models flow-16-all flow-16-soup flow-16 --shapes 5x14 16x9 12x16 --n "$N_NS" --out $out/families_served_small_16
      fe --models flow-32 --shapes 9x30 32x17 20x32 --n "$N_NS" --out $out/families_served_small_32
      fe --models flow-32-all --shapes 9x30 32x17 20x32 --n "$N_DEF_NS" --out $out/families_served_small_32_all ;;
    mix)
      fe --models flow-48-mix --shapes square --n "$N" --out $out/families_flow-48-mix
      fe --models flow-48-mix --shapes nonsquare --n "$N_NS" --out $out/families_flow-48-mix_nonsquare ;;
    table1)
      for m in flow-8-soup:8 flow-16-all:16 flow-16-soup:16 flow-32-all:32 flow-48-all:48 flow-48-soup:48; do
        python -m training.family_eval --threads "$T" --families table1 --models ${m%%:*} --shapes ${m##*:} \
          --n 1000 --out $out/families_table1_${m%%:*}
      done ;;
    best8)
      fe --models flow-8-soup --shapes 8 --n "$N8" --samples 8 --out $out/families_best8_8
      fe --models flow-16-all --shapes 16 --n "$N8" --samples 8 --out $out/families_best8_16
      fe --models flow-32-all --shapes 32 --n "$N8" --samples 8 --out $out/families_best8_32
      fe --models flow-48-all --shapes 48 --n "$N8" --samples 8 --out $out/families_best8_48 ;;
    large)
      fe --models flow-48 --shapes large --n 20 --out $out/families_large_flow-48
      fe --models flow-64-all --shapes 64 96 128 --n 20 --out $out/families_large_flow-64-all
      fe --models flow-48-all --shapes 64 96 --n 20 --out $out/families_large_flow-48-all
      fe --models flow-48-soup --shapes 64 96 --n 20 --out $out/families_large_flow-48-soup ;;
    mazedataset)
      ${MD_PYTHON:-python} scripts/maze_dataset_eval.py --threads "$T" --models flow-8-soup:3 flow-16-all:7 \
        flow-32-all:15 flow-48-all:23 --n 50 --out $out/maze_dataset_served ;;
    figure)
      python -m training.family_figure --threads "$T" --models flow-48 flow-48-soup flow-48-all --size 48 --n 2 \
        --out $out/families_plans.png ;;
    page)
      python -m training.family_report $out/families_served_{8,16,32,48,nonsquare,nonsquare_soup}.json \
        $out/families_served_{16,32,48}_all.json $out/families_served_48_soup.json $out/families_served_nonsquare_all.json $out/families_served_small_{8,16,32}.json $out/families_served_small_32_all.json \
        $out/families_flow-48-mix{,_nonsquare}.json $out/families_table1_flow-{8,16,48}-soup.json $out/families_table1_flow-{16,32,48}-all.json \
        $out/families_best8_{8,16,32,48}.json \
        $out/families_large_flow-48{,-all,-soup}.json $out/families_large_flow-64-all.json --figure $out/families_plans.png --out $out/families.md \
        ${PAGE_NOTE:+--note "$PAGE_NOTE"} ;;
    *) echo "unknown part $part" >&2; exit 2 ;;
  esac
done
