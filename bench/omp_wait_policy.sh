#!/usr/bin/env bash
# An experiment of 2026-12-15 (docs/benchmarks_omp_wait_policy.md); writes to /tmp/exp/.
# flow-16 at 1 and 128 clients, default OMP vs passive wait policy (idle machine only)
cd "$(dirname "$0")/.." && mkdir -p /tmp/exp
for pol in default PASSIVE; do
  if [ "$pol" = PASSIVE ]; then export OMP_WAIT_POLICY=PASSIVE; else unset OMP_WAIT_POLICY; fi
  timeout 400 python3 -m bench.serve_bench --sizes 16 --kinds flow --clients 1 128 --ks 1 --k-clients 8 --no-hostile \
    --duration 6 --max-warmup 20 --threads 2 --out /tmp/exp/omp_$pol.md --json /tmp/exp/omp_$pol.json > /tmp/exp/omp_$pol.log 2>&1
done
