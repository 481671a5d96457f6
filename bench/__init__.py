"""Benchmark and robustness scripts (run from the repository root):

- ``python -m bench.serve_bench``: throughput, latency, batching on vs off, the
  compute floor, best-of-K, A*; writes ``docs/benchmarks.md`` and ``bench/results.json``;
- ``python -m bench.hostile_inputs``: hostile inputs, overload and shutdown
  against a real server; prints the "input -> status" table (also part of the above);
- ``python -m bench.op_profile``: where a network call's time goes, ONNX Runtime's
  per-node profile by kind of node (also part of serve_bench);
- ``bench/loadgen.py``: the load generator, run by serve_bench in its own process.

Benchmarks are scripts, not timed tests; ``tests/robustness/`` holds the CI-safe checks.
"""
