#!/usr/bin/env bash
# Rebuild every table in docs/results/ from the committed models, in two
# 1-thread lanes (two 1-thread processes beat one 2-thread one on this CPU),
# then the learning curves.  ~12 minutes on 2 cores before flow-48 was guided (2026-12-17;
# its rows now cost up to twice as much); the two 50-step guided diff-48 runs take
# ~35 minutes each on one thread.  Usage: bash scripts/eval_all.sh [LOG]
set -eu
log=${1:-/dev/stdout}
{
  python3 -m training eval --tables 2 --sizes 8 16 32 --threads 1
  python3 -m training eval --tables verifier --sizes 8 16 32 --limit 300 --threads 1
  python3 -m training eval --tables verifier-cnn --threads 1  # the CNN's best-of-8 over the 8 symmetries (~4 min)
  python3 -m training eval --tables 2 --sizes 8 16 32 --no-guidance --threads 1  # the plain nets, beside the guided ones
  python3 -m training eval --tables 2 --sizes 48 --no-guidance --threads 1
  python3 -m training eval --tables 4 --sizes 48 --kinds diff --steps 50 --no-guidance --threads 1
  python3 -m training eval --tables 3 generalisation --sizes 48 --limit 100 --threads 1  # the served flow-48
  python3 -m training eval --tables 4 --sizes 48 --kinds flow --steps 50 --limit 300 --threads 1
  python3 -m training eval --tables 4 --sizes 48 --kinds flow --steps 30 20 10 5 1 --limit 300 --threads 1
} >> "$log" 2>&1 &
a=$!
{
  python3 -m training eval --tables 2 --sizes 48 --threads 1
  python3 -m training eval --tables 3 4 verifier generalisation --sizes 48 --limit 100 --figures --threads 1
  python3 -m training eval --tables 4 --sizes 48 --kinds diff --steps 50 --threads 1  # diff-48's 50-step target, all 1,000
  python3 -m training eval --tables verifier --sizes 48 --threads 1  # best-of-8 target, all 1,000
} >> "$log" 2>&1 &
b=$!
rc=0
wait $a || rc=$?
wait $b || rc=$?
python3 -m training curves >> "$log" 2>&1
echo "eval_all done (rc $rc)" >> "$log"
exit $rc
