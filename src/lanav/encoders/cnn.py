"""The offline default image encoder: a small CNN trained with the policy.

Conv(k, s) -> GroupNorm -> ReLU blocks, an adaptive average pool of what is left of the image to a
``pool`` x ``pool`` grid (so any resolution works), then Linear -> ReLU to ``out_dim``. Input
normalisation is fixed: (x - 0.5) * 2.
"""

from __future__ import annotations

from torch import Tensor, nn

from lanav.encoders.base import ImageEncoder, rgb_to_float


class CNNImageEncoder(ImageEncoder):
    """rgb [B, H, W, 3] (uint8 or float 0..1) -> features [B, out_dim]; trainable."""

    trainable = True

    def __init__(self, channels=(32, 64, 64), kernel_sizes=(5, 3, 3), strides=(2, 2, 2), out_dim: int = 256,
                 norm: str = "group", pool: int = 2):
        super().__init__()
        if not (len(channels) == len(kernel_sizes) == len(strides)) or not channels:
            raise ValueError(
                f"cnn channels, kernel_sizes and strides must be non-empty and of one length, got "
                f"{list(channels)}, {list(kernel_sizes)}, {list(strides)}"
            )
        if norm not in ("group", "none"):
            raise ValueError(f"cnn norm must be 'group' or 'none', got {norm!r}")
        layers: list[nn.Module] = []
        c_in = 3
        for c, k, s in zip(channels, kernel_sizes, strides):
            layers.append(nn.Conv2d(c_in, c, k, stride=s, padding=k // 2))
            if norm == "group":
                layers.append(nn.GroupNorm(max(1, c // 16), c))
            layers.append(nn.ReLU(inplace=True))
            c_in = c
        self.convs = nn.Sequential(*layers)
        if pool < 1:
            raise ValueError(f"cnn pool must be >= 1 (the side of the pooled grid), got {pool}")
        # a pooled grid (pool x pool) keeps the layout (left / right, floor / ceiling) that a global mean
        # loses: where the goal object is decides whether to turn
        self.pool = nn.AdaptiveAvgPool2d(pool)
        self.fc = nn.Sequential(nn.Linear(c_in * pool * pool, out_dim), nn.ReLU(inplace=True))
        self.out_dim = int(out_dim)

    def forward(self, rgb: Tensor) -> Tensor:
        x = (rgb_to_float(rgb) - 0.5) * 2.0
        return self.fc(self.pool(self.convs(x.to(self.fc[0].weight.dtype))).flatten(1))
