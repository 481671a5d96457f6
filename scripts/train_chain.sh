#!/usr/bin/env bash
# A time-boxed training chain on the CPU, exporting each model as it ends.
# Usage: THREADS=1 bash scripts/train_chain.sh LOG SPEC...
#   SPEC = NAME:MINUTES[:STEPS[:COOLDOWN[:INIT]]]   e.g. flow-32:60:6300:1200:runs/flow-16/last.pt
#   NAME = KIND-SIZE[-CONDITIONING] (Table 3 ablations: flow-48-none, -start_goal, -walls)
#   STEPS is the total step count (default: run until MINUTES); COOLDOWN the
#   length of the final linear lr decay (train --lr ::COOLDOWN; set STEPS so that
#   the run reaches it within MINUTES).
#   A NAME whose runs/NAME/last.pt exists is resumed exactly (--resume), else it
#   starts from INIT (the size curriculum: 16 from 8, 32 from 16, 48 from 32).
#   INIT "store" warm-restarts from model_store/NAME.pt (--resume without a runs/
#   checkpoint: its step count and history go on, the optimizer starts fresh).
# EXTRA: more train arguments for every run of the chain, e.g.
#   EXTRA="--n-train 50000 --augment" (data beyond Table 1: the tables say so);
#   an --lr in EXTRA replaces the chain's whole --lr, so give COOLDOWN there (LR:WARMUP:COOLDOWN)
# One thread per chain: on 2 cores, two 1-thread chains beat one 2-thread chain,
# and a 2-thread torch process slows ~10x when anything else runs (measured).
set -u
log=$1; shift
threads=${THREADS:-1}
for spec in "$@"; do
  IFS=: read -r name minutes steps cooldown init <<< "$spec"
  kind=${name%%-*}; size=${name#*-}; cond=${size#*-}; size=${size%%-*}
  [ "$cond" = "$size" ] && cond=all  # NAME = KIND-SIZE[-CONDITIONING], e.g. flow-48-walls
  args=(--model "$kind" --size "$size" --conditioning "$cond" --steps "${steps:-1000000}" --lr "::${cooldown:-0}" --ema-decay 0.995 --max-minutes "$minutes"
        --threads "$threads")  # no progress bar: stderr goes to LOG, not a terminal
  # shellcheck disable=SC2206  # EXTRA is split into words on purpose
  [ -n "${EXTRA:-}" ] && args+=($EXTRA)
  if [ -f "runs/$name/last.pt" ] || [ "$init" = store ]; then args+=(--resume); elif [ -n "$init" ]; then args+=(--init "$init"); fi
  echo "== $(date +%T) $name for $minutes min: ${args[*]}" >> "$log"
  python3 -m training train "${args[@]}" >> "$log" 2>&1
  python3 -m training export "runs/$name/last.pt" --eval-mazes 200 --threads "$threads" >> "$log" 2>&1
done
echo "== $(date +%T) chain done" >> "$log"
