"""What a set of nets cost together, each stretch of training counted once.

A run's history starts with its parent's, so the histories of nets that share
an ancestor form a tree: a weight soup (``training/soup.py``) and an ensemble
(``training/ensemble.py``) of such nets pay for the shared stretch once.
"""
from __future__ import annotations

import json


def common_prefix(histories: list[list[dict]]) -> list[dict]:
    prefix = []
    for rows in zip(*histories):
        if any(r != rows[0] for r in rows[1:]):
            break
        prefix.append(rows[0])
    return prefix


def lineage_cost(parts: list[dict], key: str) -> float:
    """What the sources cost together (``key``: ``cpu_seconds`` or ``seconds``),
    each stretch of training once.  A run's history starts with its parent's, so
    the histories form a tree; each source adds what it spent after the deepest
    history row it shares with a source counted before it.  Shorter histories go
    first, so an ancestor among the sources is counted by its own exact count
    (the rows are rounded to 0.1 s), and so are the runs trained on from it."""
    known: dict[tuple, float] = {}  # history prefix -> cost at its last row
    total = 0.0
    for p in sorted(parts, key=lambda p: len(p["history"])):
        rows = tuple(json.dumps(r, sort_keys=True) for r in p["history"])
        base = next((known[rows[:i]] for i in range(len(rows), 0, -1) if rows[:i] in known), 0.0)
        total += max(0.0, float(p[key]) - base)
        cost = 0.0
        for i, row in enumerate(p["history"], 1):
            if rows[:i] in known:
                cost = known[rows[:i]]
            elif "init_from" not in row:  # an init row marks where the parent ended: its cost, already known
                cost = float(row.get(key, cost))
            known.setdefault(rows[:i], cost)
        known[rows] = float(p[key])
    return total
