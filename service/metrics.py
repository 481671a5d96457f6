"""Prometheus metrics, all named ``genplanner_*`` in base units (seconds, rows).

One registry per app, so several apps in one process (tests) do not collide.
Plan-quality counters per model let an operator watch accuracy drift live:
``rate(genplanner_plans_valid_total[5m]) / rate(genplanner_plans_total[5m])``.
"""
from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest

# Request latencies range from a millisecond (cnn-8) to tens of seconds (a long
# queue in front of a 50-step diff-48).
SECONDS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 25.0, 60.0)
ROWS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096)


class ServiceMetrics:
    def __init__(self) -> None:
        r = self.registry = CollectorRegistry()
        self.requests = Counter("genplanner_requests", "POST /plan requests by model and HTTP status",
                                ["model", "status"], registry=r)
        self.request_seconds = Histogram("genplanner_request_duration_seconds", "POST /plan wall time",
                                         ["model"], buckets=SECONDS, registry=r)
        self.queue_seconds = Histogram("genplanner_queue_duration_seconds",
                                       "time from submit to a request's first model call", ["model"],
                                       buckets=SECONDS, registry=r)
        self.compute_seconds = Histogram("genplanner_compute_duration_seconds",
                                         "time from a request's first model call to its last", ["model"],
                                         buckets=SECONDS, registry=r)
        self.call_seconds = Histogram("genplanner_model_call_duration_seconds", "one batched sampler step",
                                      ["model"], buckets=SECONDS, registry=r)
        self.batch_rows = Histogram("genplanner_batch_rows", "rows per model call", ["model"],
                                    buckets=ROWS, registry=r)
        self.dropped_rows = Counter("genplanner_dropped_rows", "rows dropped before finishing",
                                    ["model", "reason"], registry=r)
        self.queue_rows = Gauge("genplanner_queue_rows", "rows waiting to join a batch", registry=r)
        self.active_rows = Gauge("genplanner_active_rows", "rows in running batches", registry=r)
        self.models_loaded = Gauge("genplanner_models_loaded", "models in the registry", registry=r)
        self.model_runtime = Gauge("genplanner_model_runtime", "1 for the runtime that runs a model's nets",
                                   ["model", "runtime"], registry=r)
        self.ready = Gauge("genplanner_ready", "1 when models are loaded and warmed up", registry=r)
        self.plans = Counter("genplanner_plans", "plans returned", ["model"], registry=r)
        self.plans_valid = Counter("genplanner_plans_valid", "plans returned that are valid", ["model"], registry=r)
        self.plans_single_path = Counter("genplanner_plans_single_path", "plans returned that are one clean path",
                                         ["model"], registry=r)
        self.samples = Counter("genplanner_samples", "candidates sampled (K per request, fewer with early_stop)",
                               ["model"], registry=r)
        self.samples_valid = Counter("genplanner_samples_valid", "candidates that were valid", ["model"],
                                     registry=r)

    def watch_batcher(self, batcher) -> None:
        self.queue_rows.set_function(lambda: batcher.queued_rows)
        self.active_rows.set_function(lambda: batcher.active_rows)

    def watch_runtimes(self, models) -> None:
        for m in models:
            self.model_runtime.labels(m.name, m.runtime).set(1)

    # callbacks of the batcher (called from its worker thread)
    def on_step(self, model: str, rows: int, seconds: float) -> None:
        self.batch_rows.labels(model).observe(rows)
        self.call_seconds.labels(model).observe(seconds)

    def on_drop(self, model: str, rows: int, reason: str) -> None:
        self.dropped_rows.labels(model, reason).inc(rows)

    def on_request(self, model: str, status: int, seconds: float) -> None:
        self.requests.labels(model, str(status)).inc()
        self.request_seconds.labels(model).observe(seconds)

    def on_plan(self, plan) -> None:
        name = plan.job.model.name
        self.queue_seconds.labels(name).observe(plan.queue_s)
        self.compute_seconds.labels(name).observe(plan.compute_s)
        self.plans.labels(name).inc()
        self.plans_valid.labels(name).inc(int(plan.metrics.validity))
        self.plans_single_path.labels(name).inc(int(plan.metrics.single_path))
        self.samples.labels(name).inc(plan.drawn)
        self.samples_valid.labels(name).inc(plan.valid_samples)

    def render(self) -> bytes:
        return generate_latest(self.registry)
