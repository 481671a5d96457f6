"""The conditional U-Net (paper §4.1): the network only — no loss, no loop.

``forward(x_t, t, cond) -> Tensor``
  x_t:  (B, 1, H, W) noisy path map (ignored when ``cfg.use_x`` is False)
  t:    (B,) float time in [0, 1] (ignored when ``cfg.time_embedding`` is False)
  cond: (B, 3, H, W) walls, start, goal masks; with ``cfg.self_cond`` a fourth
        channel, the sampler's previous x̂_0 (``genplanner.selfcond``)
  returns (B, 1, H, W)

The same class is the CNN baseline (``use_x=False, time_embedding=False``):
one pass from the condition to path logits.  Widths are small at full
resolution and grow below, where compute is cheap; self-attention runs at the
lowest resolutions so the whole maze is in view (48 / 8 = 6×6 tokens).
Written to be TorchScript-compatible.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class UNetConfig:
    base_channels: int = 32
    channel_mults: tuple[int, ...] = (1, 2, 3, 4)  # one level each; len-1 down-samplings
    res_blocks: int = 2  # residual blocks per level (encoder and decoder)
    attn_levels: tuple[int, ...] = (3,)  # levels (0 = full resolution) with self-attention
    attn_heads: int = 4
    time_embedding: bool = True
    use_x: bool = True  # False for the CNN baseline: input is the condition only
    cond_channels: int = 3
    # which condition channels the net is shown (paper Table 3 ablation):
    # "all", "walls", "start_goal" or "none"; hidden channels are zeroed.
    conditioning: str = "all"
    # one more input channel: the previous step's x̂_0 (genplanner.selfcond)
    self_cond: bool = False

    def __post_init__(self) -> None:
        if self.self_cond and not self.use_x:
            raise ValueError("self_cond needs an iterative net (use_x): a one-shot CNN has no previous estimate")
        levels = len(self.channel_mults)
        bad = [a for a in self.attn_levels if not 0 <= a < levels]
        if bad:
            raise ValueError(f"attn_levels {bad} outside the U-Net's levels 0..{levels - 1}")
        if self.res_blocks < 1:
            raise ValueError(f"res_blocks must be at least 1, got {self.res_blocks}")

    @property
    def downsample_factor(self) -> int:
        return 2 ** (len(self.channel_mults) - 1)

    @staticmethod
    def from_dict(d: dict) -> "UNetConfig":
        d = dict(d)
        for k in ("channel_mults", "attn_levels"):
            d[k] = tuple(d[k])
        return UNetConfig(**d)


def check_size(cfg: UNetConfig, height: int, width: int) -> None:
    f = cfg.downsample_factor
    if height % f or width % f:
        raise ValueError(f"grid {height}x{width} is not divisible by the U-Net's down-sampling factor {f}")


def _groups(ch: int) -> int:
    for g in (8, 4, 2):
        if ch % g == 0:
            return g
    return 1


class TimeEmbedding(nn.Module):
    """Sinusoidal features of t*1000 followed by an MLP."""

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim
        self.mlp = nn.Sequential(nn.Linear(dim, dim * 4), nn.SiLU(), nn.Linear(dim * 4, dim * 4))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
        args = t.float()[:, None] * 1000.0 * freqs[None, :]
        return self.mlp(torch.cat([torch.sin(args), torch.cos(args)], dim=1))


class ResBlock(nn.Module):
    """GroupNorm-SiLU-conv twice, with a FiLM (scale, shift) from the time embedding."""

    def __init__(self, c_in: int, c_out: int, t_dim: int):
        super().__init__()
        self.norm1 = nn.GroupNorm(_groups(c_in), c_in)
        self.conv1 = nn.Conv2d(c_in, c_out, 3, padding=1)
        self.norm2 = nn.GroupNorm(_groups(c_out), c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        self.use_t = t_dim > 0
        self.t_proj = nn.Linear(max(t_dim, 1), 2 * c_out)
        self.skip = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, temb: torch.Tensor) -> torch.Tensor:
        h = self.conv1(F.silu(self.norm1(x)))
        h = self.norm2(h)
        if self.use_t:
            scale, shift = self.t_proj(temb)[:, :, None, None].chunk(2, dim=1)
            h = h * (1 + scale) + shift
        h = self.conv2(F.silu(h))
        return h + self.skip(x)


class Attention(nn.Module):
    """Multi-head self-attention over all H*W positions, residual."""

    def __init__(self, ch: int, heads: int):
        super().__init__()
        self.heads = heads
        self.norm = nn.GroupNorm(_groups(ch), ch)
        self.qkv = nn.Conv2d(ch, 3 * ch, 1)
        self.out = nn.Conv2d(ch, ch, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        qkv = self.qkv(self.norm(x)).reshape(b, 3, self.heads, c // self.heads, h * w)
        q, k, v = qkv[:, 0], qkv[:, 1], qkv[:, 2]  # (b, heads, d, n)
        y = F.scaled_dot_product_attention(q.transpose(-1, -2), k.transpose(-1, -2), v.transpose(-1, -2))
        return x + self.out(y.transpose(-1, -2).reshape(b, c, h, w))


class Level(nn.Module):
    """res_blocks ResBlocks, each optionally followed by attention."""

    def __init__(self, chans: List[int], t_dim: int, attn: bool, heads: int):
        super().__init__()
        self.blocks = nn.ModuleList([ResBlock(chans[i], chans[i + 1], t_dim) for i in range(len(chans) - 1)])
        self.attn = nn.ModuleList([Attention(chans[i + 1], heads) if attn else nn.Identity()
                                   for i in range(len(chans) - 1)])

    def forward(self, x: torch.Tensor, temb: torch.Tensor) -> torch.Tensor:
        for block, attn in zip(self.blocks, self.attn):
            x = attn(block(x, temb))
        return x


class Upsample(nn.Module):
    """Nearest x2 then a 3x3 conv (avoids checkerboard artefacts of transposed convs)."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(F.interpolate(x, scale_factor=2.0, mode="nearest"))


CONDITIONING = {"all": (1.0, 1.0, 1.0), "walls": (1.0, 0.0, 0.0),
                "start_goal": (0.0, 1.0, 1.0), "none": (0.0, 0.0, 0.0)}


class UNet(nn.Module):
    def __init__(self, cfg: UNetConfig):
        super().__init__()
        if cfg.conditioning not in CONDITIONING:
            raise ValueError(f"conditioning must be one of {sorted(CONDITIONING)}, got {cfg.conditioning!r}")
        self.cfg = cfg
        self.register_buffer("cond_keep", torch.tensor(CONDITIONING[cfg.conditioning]).reshape(1, 3, 1, 1),
                             persistent=False)
        self.use_x = cfg.use_x
        self.use_t = cfg.time_embedding
        self.self_cond = cfg.self_cond
        self.n_cond = cfg.cond_channels
        ch = [cfg.base_channels * m for m in cfg.channel_mults]
        t_dim = cfg.base_channels * 4 if cfg.time_embedding else 0
        self.temb = TimeEmbedding(cfg.base_channels) if cfg.time_embedding else nn.Identity()
        self.stem = nn.Conv2d(cfg.cond_channels + (1 if cfg.use_x else 0) + (1 if cfg.self_cond else 0),
                              ch[0], 3, padding=1)
        n = cfg.res_blocks
        self.down = nn.ModuleList()
        self.pool = nn.ModuleList()
        for i, c in enumerate(ch):
            c_prev = ch[0] if i == 0 else ch[i - 1]
            self.down.append(Level([c_prev] + [c] * n, t_dim, i in cfg.attn_levels, cfg.attn_heads))
            # strided-conv down-sampling; the lowest level has none
            self.pool.append(nn.Conv2d(c, c, 3, stride=2, padding=1) if i < len(ch) - 1 else nn.Identity())
        self.mid = Level([ch[-1], ch[-1]], t_dim, True, cfg.attn_heads)
        self.up = nn.ModuleList()
        self.upsample = nn.ModuleList()
        for i in reversed(range(len(ch))):
            c_below = ch[-1] if i == len(ch) - 1 else ch[i + 1]
            if i < len(ch) - 1:
                self.upsample.append(Upsample(c_below, ch[i]))
                c_in = 2 * ch[i]
            else:
                self.upsample.append(nn.Identity())
                c_in = ch[i] + c_below
            self.up.append(Level([c_in] + [ch[i]] * n, t_dim, i in cfg.attn_levels, cfg.attn_heads))
        self.head_norm = nn.GroupNorm(_groups(ch[0]), ch[0])
        self.head = nn.Conv2d(ch[0], 1, 3, padding=1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        want = self.n_cond + (1 if self.self_cond else 0)
        if cond.dim() != 4 or cond.shape[1] != want:
            raise RuntimeError(f"cond must have {want} channels (B, {want}, H, W), got shape {cond.shape}")
        prev = cond[:, self.n_cond:]  # the previous x̂_0 (self_cond), else empty
        cond = cond[:, :self.n_cond] * self.cond_keep.to(cond.dtype)
        if self.self_cond:
            cond = torch.cat([cond, prev], dim=1)
        h_in = torch.cat([x_t, cond], dim=1) if self.use_x else cond
        if self.use_t:
            temb = self.temb(t)
        else:
            temb = torch.zeros(cond.shape[0], 1, device=cond.device, dtype=cond.dtype)
        h = self.stem(h_in)
        skips: List[torch.Tensor] = []
        for level, pool in zip(self.down, self.pool):
            h = level(h, temb)
            skips.append(h)
            h = pool(h)
        h = self.mid(h, temb)
        for i, (up, level) in enumerate(zip(self.upsample, self.up)):
            h = up(h)
            h = level(torch.cat([h, skips[len(skips) - 1 - i]], dim=1), temb)
        return self.head(F.silu(self.head_norm(h)))


def count_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
