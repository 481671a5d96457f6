"""A tiny run config for the training tests (and the DDP worker script)."""
from __future__ import annotations

from training.data import DataConfig
from training.train import RunConfig, TrainConfig, model_config_for

TINY_DATA = DataConfig(size=8, n_train=64, n_eval=16, min_length=1, seed=0)


def tiny_run(kind: str = "flow", steps: int = 6, **train_kw) -> RunConfig:
    model = model_config_for(kind, base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(1,))
    kw = dict(kind=kind, steps=steps, batch_size=8, lr=1e-3, warmup=4, ema_decay=0.9,
              precision="fp32", eval_every=1000, eval_mazes=4, ckpt_every=1000)
    kw.update(train_kw)
    return RunConfig(TINY_DATA, model, TrainConfig(**kw))
