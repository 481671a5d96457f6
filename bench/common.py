"""Shared pieces of the bench scripts: real servers in subprocesses, the model
store, the maze pool, Prometheus scraping and a description of the machine.

Everything talks to 127.0.0.1 only.  A server is ``python -m service`` with
``GENPLANNER_*`` settings in its environment, exactly as an operator starts it.
"""
from __future__ import annotations

import datetime as dt
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # `python bench/x.py` as well as `python -m bench.x`
    sys.path.insert(0, str(ROOT))

from genplanner import codec  # noqa: E402
from genplanner.maze import Maze  # noqa: E402


# --- the model store ----------------------------------------------------------

def store_cards(store: Path) -> dict[str, dict]:
    """name -> card of every ``<name>.pt`` + ``<name>.json`` pair in the store."""
    cards = {}
    for pt in sorted(Path(store).glob("*.pt")):
        card_path = pt.with_suffix(".json")
        if card_path.exists():
            cards[pt.stem] = json.loads(card_path.read_text())
    return cards


def pick_model(cards: dict[str, dict], kind: str, size: int) -> tuple[str | None, str]:
    """(name, note): the default model of ``kind`` at ``size``, else the largest
    one of that kind below it (None if the kind is absent); the note says which."""
    have = {int(c["grid_size"]): n for n, c in cards.items()
            if c.get("kind") == kind and c.get("conditioning", "all") == "all"}
    if size in have:
        return have[size], f"{kind} {size}x{size}: {have[size]}"
    smaller = [s for s in have if s < size]
    if not smaller:
        return None, f"{kind} {size}x{size}: not in the store (sizes {sorted(have)})"
    s = max(smaller)
    return have[s], f"{kind} {size}x{size}: not in the store; using {have[s]}, the largest {kind} model"


def subset_store(store: Path, names: list[str]) -> Path:
    """A temporary store holding only ``names`` (symlinks), so servers start fast,
    with the autoguidance guides their cards name (``guides/NAME.pt`` and its card)."""
    out = Path(tempfile.mkdtemp(prefix="genplanner_bench_store_"))
    for n in names:
        for ext in (".pt", ".json"):
            (out / f"{n}{ext}").symlink_to((Path(store) / f"{n}{ext}").resolve())
        entry = json.loads((Path(store) / f"{n}.json").read_text()).get("guidance")
        if entry:
            guide = Path(entry["guide"])
            for ext in (".pt", ".json"):
                src = (Path(store) / guide).with_suffix(ext)
                dest = (out / guide).with_suffix(ext)
                dest.parent.mkdir(parents=True, exist_ok=True)
                if src.exists() and not dest.exists():
                    dest.symlink_to(src.resolve())
    return out


def maze_pool(size: int, n: int, seed: int = 0) -> list[Maze]:
    """n mazes of the Table-1 distribution at ``size`` (the first of the eval
    split for seed 0), generated here, so no dataset file is needed."""
    from training.data import DataConfig, TABLE1, generate_split

    min_length = TABLE1.get(size, {"min_length": max(1, size // 3)})["min_length"]
    cfg = DataConfig(size=size, n_train=0, n_eval=n, min_length=min_length, seed=seed)
    a = generate_split(cfg, "eval", workers=1)
    return [Maze.from_masks(a["walls"][i], a["start"][i], a["goal"][i]) for i in range(n)]


def plan_body(maze: Maze, model: str, steps: int, samples: int, seed: int) -> bytes:
    return json.dumps({"maze": {"grid": codec.format_grid(maze)}, "model": model, "steps": steps,
                       "samples": samples, "seed": seed}).encode()


# --- servers --------------------------------------------------------------------

def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Server:
    """``python -m service`` in a subprocess on a free loopback port."""

    store: Path
    env: dict[str, str] = field(default_factory=dict)  # GENPLANNER_* overrides
    name: str = "server"
    port: int = 0
    proc: subprocess.Popen | None = None
    log_path: Path | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, ready_timeout_s: float = 300.0) -> "Server":
        self.port = self.port or free_port()
        env = dict(os.environ, GENPLANNER_MODEL_STORE=str(self.store), GENPLANNER_HOST="127.0.0.1",
                   GENPLANNER_PORT=str(self.port), GENPLANNER_LOG_LEVEL="warning", **self.env)
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        fd, log = tempfile.mkstemp(prefix=f"genplanner_{self.name}_", suffix=".log")
        self.log_path = Path(log)
        self.proc = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env,
                                     stdout=fd, stderr=subprocess.STDOUT)
        os.close(fd)
        end = time.monotonic() + ready_timeout_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                tail = self.log_tail()
                self.stop()
                raise RuntimeError(f"{self.name} exited with {self.proc.returncode}:\n{tail}")
            try:
                if httpx.get(self.url + "/readyz", timeout=2).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        tail = self.log_tail()
        self.stop()
        raise RuntimeError(f"{self.name} not ready after {ready_timeout_s} s:\n{tail}")

    def cpu_seconds(self) -> float | None:
        """User + system CPU time the server process has used so far (Linux /proc)."""
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, AttributeError, IndexError):
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def log_tail(self, n: int = 40) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])

    def rss_mb(self) -> dict[str, float]:
        """Resident memory of the server process now and its peak (VmHWM), MiB."""
        out = {}
        try:
            for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
                key, _, value = line.partition(":")
                if key in ("VmRSS", "VmHWM"):
                    out[key] = int(value.split()[0]) / 1024
        except (OSError, AttributeError):
            pass
        return {"rss": out.get("VmRSS", float("nan")), "peak": out.get("VmHWM", float("nan"))}

    def terminate(self) -> None:
        """SIGTERM, as an orchestrator stops a pod; returns at once."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)

    def stop(self, timeout_s: float = 60.0) -> int | None:
        """SIGTERM and wait (SIGKILL after timeout_s); removes the log file."""
        if self.proc is None:
            return None
        self.terminate()
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()  # our own child, started above
            self.proc.wait()
        if self.log_path is not None:
            self.log_path.unlink(missing_ok=True)
        return self.proc.returncode

    def __enter__(self) -> "Server":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_idle(url: str, timeout_s: float = 120.0) -> bool:
    """Until the server has no queued or active rows (after a run was cut off)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = scrape(url)
        if m.get(("genplanner_queue_rows", ()), 0) == 0 and m.get(("genplanner_active_rows", ()), 0) == 0:
            return True
        time.sleep(0.2)
    return False


# --- Prometheus -------------------------------------------------------------------

def scrape(url: str) -> dict[tuple[str, tuple], float]:
    """{(sample name, sorted label items): value} from GET /metrics."""
    from prometheus_client.parser import text_string_to_metric_families

    text = httpx.get(url + "/metrics", timeout=10).text
    return {(s.name, tuple(sorted(s.labels.items()))): s.value
            for fam in text_string_to_metric_families(text) for s in fam.samples}


def histogram_delta(before: dict, after: dict, name: str, model: str) -> dict:
    """count, sum and per-bucket counts (le -> n, not cumulative) of one model's
    histogram between two scrapes."""
    def get(m, suffix, extra=()):
        return m.get((name + suffix, tuple(sorted((("model", model), *extra)))), 0.0)

    count = get(after, "_count") - get(before, "_count")
    total = get(after, "_sum") - get(before, "_sum")
    les = sorted({dict(k[1])["le"] for k in after if k[0] == name + "_bucket" and dict(k[1]).get("model") == model},
                 key=float)
    cum = [get(after, "_bucket", (("le", le),)) - get(before, "_bucket", (("le", le),)) for le in les]
    buckets = {le: int(c - p) for le, c, p in zip(les, cum, [0.0] + cum[:-1]) if c - p}
    return {"count": int(count), "sum": total, "mean": total / count if count else None, "buckets": buckets}


# --- the machine ---------------------------------------------------------------------

def machine() -> dict:
    """What the numbers were measured on."""
    import torch

    cpu = platform.processor() or platform.machine()
    flags = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and cpu in ("", platform.machine()):
                cpu = line.split(":", 1)[1].strip()
            if line.startswith("flags") and not flags:
                flags = line
    except OSError:
        pass
    mem_gb = None
    try:
        mem_gb = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (ValueError, OSError):
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, False
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {"cpu": cpu, "logical_cpus": os.cpu_count(), "avx512": "avx512f" in flags, "amx": "amx_tile" in flags,
            "memory_gib": mem_gb, "python": platform.python_version(), "torch": torch.__version__,
            "os": f"{platform.system()} {platform.release()}", "git_commit": commit, "git_dirty": dirty,
            "load_average_at_start": None if load is None else [round(v, 2) for v in load],
            "date_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def percentile(values: list[float], q: float) -> float | None:
    """Linear-interpolated percentile (q in 0..100); None for no values."""
    if not values:
        return None
    v = sorted(values)
    pos = (len(v) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (pos - lo)


def replace_section(doc: Path, begin: str, end: str, text: str) -> bool:
    """Replace what lies between the ``begin`` and ``end`` markers of ``doc``
    (a section of docs/benchmarks.md that one benchmark refreshes alone); False
    if the file or either marker is missing."""
    if not doc.exists():
        return False
    whole = doc.read_text()
    if begin not in whole or end not in whole:
        return False
    head, rest = whole.split(begin, 1)
    doc.write_text(head + begin + "\n" + text + "\n" + end + rest.split(end, 1)[1])
    return True


def emit_section(table: str, res: dict, json_path: Path | None, update_doc: bool, begin: str, end: str,
                 what: str) -> bool:
    """What a benchmark with a refreshable section of docs/benchmarks.md does
    with its table: print it, write ``res`` to ``json_path`` (if given) and, with
    ``update_doc``, replace the section; False if the doc has no such section."""
    print(table)
    if json_path:
        json_path.write_text(json.dumps(res, indent=1))
    if update_doc and not replace_section(ROOT / "docs" / "benchmarks.md", begin, end, table):
        print(f"docs/benchmarks.md has no {what} section; run bench.serve_bench", file=sys.stderr)
        return False
    return True
