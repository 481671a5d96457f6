"""Run by ``torch.distributed.run`` from test_train_ddp.py: a tiny DDP training
run on gloo; each rank saves the weights it ends with to OUT/rank{R}.pt.

usage: python -m torch.distributed.run --nproc_per_node=2 --standalone \
           ddp_worker.py OUT DATA_DIR
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for tiny_run

import torch  # noqa: E402
import torch.distributed as dist  # noqa: E402

from tiny_run import tiny_run  # noqa: E402
from training.train import train  # noqa: E402


def main() -> None:
    out, data_dir = Path(sys.argv[1]), Path(sys.argv[2])
    torch.set_num_threads(1)
    assert int(os.environ["WORLD_SIZE"]) == 2
    # different global RNG per rank, so nothing but DDP and the run's own seed
    # can make the ranks agree
    torch.manual_seed(1000 + int(os.environ["RANK"]))
    st = train(tiny_run("flow", steps=3, batch_size=4), out / "run", data_dir, progress=False)
    rank = dist.get_rank()
    torch.save({"model": st.model.state_dict(), "ema": st.ema.state_dict(), "step": st.step,
                "world": dist.get_world_size()}, out / f"rank{rank}.pt")
    dist.barrier()
    dist.destroy_process_group()


if __name__ == "__main__":
    main()
