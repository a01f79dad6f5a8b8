"""The Polar Transformer: AoP frames + UTC → solar-elevation curve (with σ) → latitude, longitude.

The model of Aghajanzadeh et al., "Global Underwater Geolocation from
Time-Lapse Polarization Imagery" (§3.2, Fig. 5), in one file:

1. A shallow CNN turns every frame xᵢ (aop3: cos 2θ, sin 2θ, DoLP) into a
   descriptor hᵢ. Frames are first area-averaged to ``image_size`` (the
   library stores 64×64; the default model runs at 32×32, 2×2 means);
   global average pooling after the last convolution makes hᵢ blind to
   where in the image the pattern sits, as the heading only rotates it.
2. Tokens zᵢ = [hᵢ; t̃ᵢ; sin 2πd̃, cos 2πd̃], projected to ``d_model``, plus
   a learned position embedding pᵢ (one per sample slot).
3. A ViT encoder (pre-norm blocks) over [summary; z₁..z_T]; absent frames
   (mask False) are never attended to.
4. A per-sample MLP decodes [encoder state ᵢ; summary] into the elevation
   ŝᵢ and, beyond the paper, a per-sample σᵢ (heteroscedastic loss), so the
   shared solver can weight samples by the model's own confidence.
5. A point transformer over the "point cloud" (ŝᵢ/90°, t̃ᵢ, e(d)) regresses
   a unit vector ĉ on the sphere (latitude, longitude follow from it).
   ``point_attention="absolute"`` attends over point features that carry
   the coordinates themselves (the paper's choice); ``"relative"`` adds a
   learned per-head bias of the coordinate differences pᵢ − pⱼ to the
   attention logits (Zhao et al. 2021's relative position encoding, in its
   scalar-attention form).

By default (``detach_curve``) the point cloud receives ŝ with its gradient
stopped: the curve is an estimate of a physical quantity that the shared
solver also consumes, and letting the location loss pass back into it lets
the network bend the curve into a code for the location (a tiny model
memorising a few sequences does exactly that: a flat curve, a perfect
head). The paper trains end to end; ``detach_curve=False`` does so.

The loss (:func:`polar_loss`) is λ_elev·[MSE(ŝ) + Gaussian NLL(σ | ŝ held
fixed)] + λ_geo·(1 − ⟨ĉ, c⟩). The mean is trained by the paper's MSE
alone; σ comes from its own small MLP on the curve's features with their
gradient stopped, so it learns the size of the residual without pulling
the mean or the trunk (an NLL through shared features first inflates σ
and flattens the curve; cf. β-NLL).

Ablation switches (paper Fig. 8): ``use_day_of_year``, ``point_attention``,
``point_head="mlp"``, ``use_encoder``, ``seq_len`` = 128; trajectory
dropout is a training option (:mod:`learned.data`); :mod:`learned.ablation`
trains and scores one model per switch.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from
   Time-Lapse Polarization Imagery" (§3.2, Fig. 5, Fig. 8).
.. [2] A. Dosovitskiy et al., "An Image is Worth 16x16 Words", ICLR (2021).
.. [3] H. Zhao, L. Jiang, J. Jia, P. Torr, V. Koltun, "Point Transformer", ICCV (2021).
.. [4] M. Seitzer et al., "On the Pitfalls of Heteroscedasticity Estimation
   with Probabilistic Neural Networks", ICLR (2022) (β-NLL).
"""

from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn as nn
import torch.nn.functional as F

ELEVATION_SCALE_DEG = 90.0  # curve values are predicted as elevation / 90°


@dataclasses.dataclass(frozen=True)
class PolarTransformerConfig:
    """Sizes and switches; stored beside every checkpoint so the model can be rebuilt from it."""

    seq_len: int = 64                 # sample slots (paper: 64; ablation: 128)
    image_size: int = 32              # frames are area-averaged to this (library stores 64)
    in_channels: int = 3              # aop3: cos 2θ, sin 2θ, DoLP
    cnn_channels: tuple[int, ...] = (16, 32, 64, 64)  # one stride-2 3×3 conv each
    feature_dim: int = 64             # H of hᵢ
    d_model: int = 128
    n_layers: int = 4
    n_heads: int = 4
    mlp_ratio: int = 4
    dropout: float = 0.0
    curve_hidden: int = 128
    point_dim: int = 64
    point_layers: int = 2
    point_heads: int = 4
    use_day_of_year: bool = True      # ablation: no e(d) token (zeros in its place)
    use_encoder: bool = True          # ablation: no ViT, summary = mean of the tokens
    point_head: str = "transformer"   # or "mlp" (ablation)
    point_attention: str = "absolute"  # or "relative" (ablation)
    sigma_min_deg: float = 0.05       # σ floor, keeps the NLL finite
    detach_curve: bool = True         # the point cloud sees ŝ without passing the geo loss back into it

    def __post_init__(self):
        object.__setattr__(self, "cnn_channels", tuple(int(c) for c in self.cnn_channels))
        if self.point_head not in ("transformer", "mlp"):
            raise ValueError(f"point_head {self.point_head!r}: choose transformer or mlp")
        if self.point_attention not in ("absolute", "relative"):
            raise ValueError(f"point_attention {self.point_attention!r}: choose absolute or relative")
        if self.d_model % self.n_heads or self.point_dim % self.point_heads:
            raise ValueError("d_model must divide by n_heads and point_dim by point_heads")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["cnn_channels"] = list(self.cnn_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PolarTransformerConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown model config keys {sorted(unknown)}")
        return cls(**d)


class FrameCNN(nn.Module):
    """Shallow CNN: [N, C, S, S] → [N, feature_dim]."""

    def __init__(self, cfg: PolarTransformerConfig):
        super().__init__()
        layers, c_in = [], cfg.in_channels
        for c in cfg.cnn_channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.GELU()]
            c_in = c
        self.convs = nn.Sequential(*layers)
        self.proj = nn.Linear(c_in, cfg.feature_dim)

    def forward(self, x):
        x = self.convs(x)                       # (N, C', S/16, S/16)
        return self.proj(x.mean(dim=(2, 3)))    # (N, H)


class Attention(nn.Module):
    """Multi-head self-attention with a key mask and an optional additive logit bias."""

    def __init__(self, dim: int, heads: int, dropout: float):
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x, key_mask, bias=None):
        B, T, C = x.shape
        q, k, v = self.qkv(x).view(B, T, 3, self.heads, C // self.heads).permute(2, 0, 3, 1, 4)  # 3×(B, h, T, c)
        allowed = key_mask[:, None, None, :]                    # (B, 1, 1, T)
        if bias is None:
            mask = allowed
        else:
            mask = bias.masked_fill(~allowed, float("-inf"))    # (B, h, T, T)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask,
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.out(y.transpose(1, 2).reshape(B, T, C))    # (B, T, C)


class Block(nn.Module):
    """Pre-norm transformer block."""

    def __init__(self, dim: int, heads: int, mlp_ratio: int, dropout: float):
        super().__init__()
        self.ln1, self.ln2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = Attention(dim, heads, dropout)
        self.mlp = nn.Sequential(nn.Linear(dim, mlp_ratio * dim), nn.GELU(), nn.Linear(mlp_ratio * dim, dim),
                                 nn.Dropout(dropout))

    def forward(self, x, key_mask, bias=None):
        x = x + self.attn(self.ln1(x), key_mask, bias)
        return x + self.mlp(self.ln2(x))


class PointTransformer(nn.Module):
    """(ŝ, t̃, e(d)) point cloud [B, T, 4] → unnormalised location vector [B, 3]."""

    def __init__(self, cfg: PolarTransformerConfig):
        super().__init__()
        d = cfg.point_dim
        self.relative = cfg.point_attention == "relative"
        self.heads = cfg.point_heads
        self.embed = nn.Sequential(nn.Linear(4, d), nn.GELU(), nn.Linear(d, d))
        self.blocks = nn.ModuleList(Block(d, cfg.point_heads, cfg.mlp_ratio, cfg.dropout)
                                    for _ in range(cfg.point_layers))
        if self.relative:
            self.rel = nn.Sequential(nn.Linear(4, d), nn.GELU(), nn.Linear(d, cfg.point_heads))
        self.head = nn.Sequential(nn.LayerNorm(2 * d), nn.Linear(2 * d, d), nn.GELU(), nn.Linear(d, 3))

    def forward(self, pts, mask):
        # Both variants embed each point's own values; the relative one also
        # biases every attention logit by a learned function of pᵢ − pⱼ.
        x = self.embed(pts)                                               # (B, T, d)
        bias = None
        if self.relative:
            rel = pts[:, :, None, :] - pts[:, None, :, :]                 # (B, T, T, 4)
            bias = self.rel(rel).permute(0, 3, 1, 2)                      # (B, h, T, T)
        for blk in self.blocks:
            x = blk(x, mask, bias)
        m = mask[..., None].to(x.dtype)
        mean = (x * m).sum(1) / m.sum(1).clamp_min(1.0)                   # (B, d)
        mx = x.masked_fill(~mask[..., None], float("-inf")).amax(1)       # (B, d)
        return self.head(torch.cat([mean, mx], -1))                       # (B, 3)


class PointMLP(nn.Module):
    """Ablation: the flattened point cloud (absent points zero) → location vector [B, 3]."""

    def __init__(self, cfg: PolarTransformerConfig):
        super().__init__()
        d = cfg.point_dim
        self.net = nn.Sequential(nn.Linear(5 * cfg.seq_len, 4 * d), nn.GELU(), nn.Linear(4 * d, d),
                                 nn.GELU(), nn.Linear(d, 3))

    def forward(self, pts, mask):
        m = mask[..., None].to(pts.dtype)
        return self.net(torch.cat([pts * m, m], -1).flatten(1))


class PolarTransformer(nn.Module):
    """Frames, times and day of year → elevation curve, per-sample σ, location unit vector."""

    def __init__(self, cfg: PolarTransformerConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.cnn = FrameCNN(cfg)
        self.token = nn.Linear(cfg.feature_dim + 3, d)
        self.pos = nn.Parameter(torch.zeros(1, cfg.seq_len, d))
        self.summary = nn.Parameter(torch.zeros(1, 1, d))
        self.blocks = nn.ModuleList(Block(d, cfg.n_heads, cfg.mlp_ratio, cfg.dropout) for _ in range(cfg.n_layers)) \
            if cfg.use_encoder else nn.ModuleList()
        self.ln = nn.LayerNorm(d)
        self.curve = nn.Sequential(nn.Linear(2 * d, cfg.curve_hidden), nn.GELU(),
                                   nn.Linear(cfg.curve_hidden, cfg.curve_hidden), nn.GELU(),
                                   nn.Linear(cfg.curve_hidden, 1))
        self.sigma = nn.Sequential(nn.Linear(2 * d, cfg.curve_hidden), nn.GELU(), nn.Linear(cfg.curve_hidden, 1))
        self.point = PointTransformer(cfg) if cfg.point_head == "transformer" else PointMLP(cfg)
        nn.init.normal_(self.pos, std=0.02)
        nn.init.normal_(self.summary, std=0.02)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def forward(self, frames, t_day, doy, mask):
        """Run the model.

        Parameters
        ----------
        frames : float [B, T, 3, H, W]   aop3 frames (absent frames may hold anything; they are masked)
        t_day : float [B, T]             t̃: UTC seconds since the first present frame's UTC midnight / 86400
        doy : float [B]                  d̃ ∈ [0, 1): day of year of that midnight / days in its year
        mask : bool [B, T]               True = frame present

        Returns
        -------
        dict with ``elevation_deg`` [B, T], ``sigma_deg`` [B, T], ``vector`` [B, 3] (unit norm).
        """
        cfg = self.cfg
        B, T, C, H, W = frames.shape
        if T > cfg.seq_len:
            raise ValueError(f"{T} samples but the model has {cfg.seq_len} slots; subsample first")
        x = frames.reshape(B * T, C, H, W)
        if (H, W) != (cfg.image_size, cfg.image_size):
            x = F.adaptive_avg_pool2d(x, cfg.image_size)                 # (B·T, 3, S, S) area means
        h = self.cnn(x).view(B, T, -1)                                     # (B, T, H)
        ang = 2 * math.pi * doy
        e = torch.stack([torch.sin(ang), torch.cos(ang)], -1)             # (B, 2)
        if not cfg.use_day_of_year:
            e = torch.zeros_like(e)
        e = e[:, None, :].expand(B, T, 2)                                  # (B, T, 2)
        z = self.token(torch.cat([h, t_day[..., None], e], -1)) + self.pos[:, :T]  # (B, T, d)
        if cfg.use_encoder:
            s = torch.cat([self.summary.expand(B, 1, -1), z], 1)            # (B, 1+T, d)
            keys = torch.cat([torch.ones(B, 1, dtype=torch.bool, device=mask.device), mask], 1)
            for blk in self.blocks:
                s = blk(s, keys)
            s = self.ln(s)
            summary, tokens = s[:, :1], s[:, 1:]                            # (B, 1, d), (B, T, d)
        else:
            tokens = self.ln(z)
            m = mask[..., None].to(z.dtype)
            summary = (tokens * m).sum(1, keepdim=True) / m.sum(1, keepdim=True).clamp_min(1.0)
        feats = torch.cat([tokens, summary.expand(B, T, -1)], -1)          # (B, T, 2d)
        elev = ELEVATION_SCALE_DEG * self.curve(feats)[..., 0]             # (B, T) [°]
        # σ reads the same features with their gradient stopped: the NLL never reshapes the curve's trunk.
        sigma = cfg.sigma_min_deg + ELEVATION_SCALE_DEG * F.softplus(self.sigma(feats.detach())[..., 0] - 3.0)
        s_hat = (elev.detach() if cfg.detach_curve else elev) / ELEVATION_SCALE_DEG
        pts = torch.cat([s_hat[..., None], t_day[..., None], e], -1)      # (B, T, 4)
        vec = F.normalize(self.point(pts, mask), dim=-1)                   # (B, 3)
        return {"elevation_deg": elev, "sigma_deg": sigma, "vector": vec}


def polar_loss(out: dict, target_elev_deg, target_vector, mask, *, lambda_elev: float = 1.0,
               lambda_geo: float = 1.0, heteroscedastic: bool = True) -> dict:
    """The training loss and its parts (masked samples carry no weight).

    ``elev_mse`` is in units of (elevation/90°)²; ``nll`` is the Gaussian
    negative log-likelihood of the residual under σ with the mean held
    fixed; ``geo`` = 1 − ⟨ĉ, c⟩.
    """
    m = mask.to(out["elevation_deg"].dtype)
    n = m.sum().clamp_min(1.0)
    r = (out["elevation_deg"] - target_elev_deg) / ELEVATION_SCALE_DEG
    mse = (r.square() * m).sum() / n
    s = out["sigma_deg"] / ELEVATION_SCALE_DEG
    nll = ((0.5 * (r.detach() / s).square() + torch.log(s)) * m).sum() / n
    geo = (1.0 - (out["vector"] * target_vector).sum(-1)).mean()
    elev_term = mse + nll if heteroscedastic else mse
    total = lambda_elev * elev_term + lambda_geo * geo
    return {"loss": total, "elev_mse": mse.detach(), "nll": nll.detach(), "geo": geo.detach()}


__all__ = ["PolarTransformerConfig", "PolarTransformer", "polar_loss", "ELEVATION_SCALE_DEG"]
