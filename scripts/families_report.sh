#!/usr/bin/env bash
# Every measurement of docs/results/families.md, then the page itself.
# Usage: bash scripts/families_report.sh [PART...]   (default: all parts, in order)
#   served   the served default of each kind at each size: the model the service
#            picks for a maze of that size (the smallest grid that holds it; at
#            one grid a model trained on the families first), K = 1
#   mix      flow-48-mix (served by name) at every size, K = 1
#   best8    verified best-of-8 of the served flow defaults
#   large    the 48-grid nets on 96x96 and 128x128 mazes (report only)
#   figure   a few plans per family (docs/results/families_plans.png)
#   page     docs/results/families.md from the JSON files
# N (default 30) mazes per cell, N_NS (default 20) on the non-square shapes,
# N8 (default 10) for best-of-8; THREADS (default 1) torch threads per process.
# FLOW16 names the served flow model at 16 (flow-16, or flow-16-mix once it is the default).
set -eu
N=${N:-30}; N_NS=${N_NS:-20}; N8=${N8:-10}; T=${THREADS:-1}; FLOW16=${FLOW16:-flow-16}
out=docs/results
fe() { python -m training.family_eval --threads "$T" --families table1 random open dfs kruskal prim wilson braid \
  percolation rooms caves blocks "$@"; }
parts=${*:-served mix best8 large figure page}
for part in $parts; do
  case $part in
    served)
      fe --models flow-8 cnn-8 diff-8 --shapes 8 --n "$N" --out $out/families_served_8
      fe --models "$FLOW16" cnn-16 diff-16 --shapes 16 --n "$N" --out $out/families_served_16
      fe --models flow-32 cnn-32 diff-32 --shapes 32 --n "$N" --out $out/families_served_32
      fe --models flow-48 cnn-48 diff-48 --shapes 48 --n "$N" --out $out/families_served_48
      fe --models flow-48 cnn-48 diff-48 --shapes nonsquare --n "$N_NS" --out $out/families_served_nonsquare ;;
    mix)
      fe --models flow-48-mix --shapes square --n "$N" --out $out/families_flow-48-mix
      fe --models flow-48-mix --shapes nonsquare --n "$N_NS" --out $out/families_flow-48-mix_nonsquare ;;
    best8)
      fe --models flow-8 --shapes 8 --n "$N8" --samples 8 --out $out/families_best8_8
      fe --models "$FLOW16" --shapes 16 --n "$N8" --samples 8 --out $out/families_best8_16
      fe --models flow-32 --shapes 32 --n "$N8" --samples 8 --out $out/families_best8_32
      fe --models flow-48 flow-48-mix --shapes 48 --n "$N8" --samples 8 --out $out/families_best8_48 ;;
    large)
      for m in flow-48 flow-48-mix; do fe --models $m --shapes large --n 20 --out $out/families_large_$m; done ;;
    figure)
      python -m training.family_figure --threads "$T" --models flow-48 flow-48-mix --size 48 --n 2 \
        --out $out/families_plans.png ;;
    page)
      python -m training.family_report $out/families_served_{8,16,32,48,nonsquare}.json \
        $out/families_flow-48-mix{,_nonsquare}.json $out/families_best8_{8,16,32,48}.json \
        $out/families_large_flow-48{,-mix}.json --figure $out/families_plans.png --out $out/families.md ;;
    *) echo "unknown part $part" >&2; exit 2 ;;
  esac
done
