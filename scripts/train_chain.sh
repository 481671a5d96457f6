#!/usr/bin/env bash
# The session-1 training chain: every kind at 8, then fine-tuned up the sizes
# (16 from 8, 32 from 16, 48 from 32), each run time-boxed, exported as it ends.
# Usage: bash scripts/train_chain.sh [minutes-scale]   (logs in runs/chain.log)
set -u
scale=${1:-1}
declare -A MIN=( [flow-8]=3 [diff-8]=3 [cnn-8]=1.5 [flow-16]=10 [diff-16]=8 [cnn-16]=3
                 [flow-32]=12 [diff-32]=10 [cnn-32]=4 [flow-48]=15 [diff-48]=12 [cnn-48]=5 )
prev=8
for size in 8 16 32 48; do
  for kind in flow diff cnn; do
    name=$kind-$size
    init=""
    [ "$size" != 8 ] && init="--init runs/$kind-$prev/last.pt"
    m=$(python3 -c "print(${MIN[$name]} * $scale)")
    echo "== $(date +%T) $name for $m min $init" >> runs/chain.log
    python3 -m training train --model $kind --size $size --steps 1000000 --ema-decay 0.995 \
      --max-minutes "$m" $init --no-progress >> runs/chain.log 2>&1
    python3 -m training export runs/$name/last.pt --eval-mazes 200 >> runs/chain.log 2>&1
  done
  prev=$size
done
echo "== $(date +%T) chain done" >> runs/chain.log
