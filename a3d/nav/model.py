"""DroNet's ResNet-8 with a Spatial Pyramid Pooling layer: one model for 112, 224 and 448 px.

The trunk follows uzh-rpg's ``cnn_models.resnet8`` layer for layer: a 5x5/2 convolution
with 32 filters and a 3x3/2 max-pool, then three residual blocks (32, 64, 128 filters)
whose two 3x3 convolutions are pre-activated (BatchNorm -> ReLU -> conv, the first with
stride 2) and whose shortcut is a 1x1/2 convolution. DroNet flattens the last block's
output, which ties the model to one input size; A3D (Sec. III-B, Fig. 7) inserts SPP
pooling there instead, so the head always sees ``128 * (1 + 4 + 16)`` features.

The model takes grayscale images scaled to [0, 1] (DroNet's ``rescale=1/255``) and
returns the steering angle in radians (right positive) and the collision probability.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

SPP_LEVELS: tuple[int, ...] = (1, 2, 4)
BLOCK_FILTERS: tuple[int, ...] = (32, 64, 128)
STEM_FILTERS = 32
SPP_FEATURES = BLOCK_FILTERS[-1] * sum(n * n for n in SPP_LEVELS)


def adaptive_windows(size: int, bins: int) -> list[tuple[int, int]]:
    """The [start, end) windows that ``AdaptiveMaxPool2d`` uses along one axis.

    Bin ``i`` covers ``floor(i * size / bins)`` to ``ceil((i + 1) * size / bins)``; the
    windows overlap and differ in length when ``bins`` does not divide ``size``, which
    is why a single fixed-kernel pooling cannot express them.
    """
    if size < 1 or bins < 1:
        raise ValueError(f"adaptive_windows needs size >= 1 and bins >= 1, got {size}, {bins}")
    return [((i * size) // bins, -((-(i + 1) * size) // bins)) for i in range(bins)]


class PreActResidualBlock(nn.Module):
    """BN -> ReLU -> conv3x3/2 -> BN -> ReLU -> conv3x3, plus a 1x1/2 conv shortcut."""

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.bn1 = nn.BatchNorm2d(in_ch)
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride=2, padding=1)
        self.bn2 = nn.BatchNorm2d(out_ch)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, stride=1, padding=1)
        self.shortcut = nn.Conv2d(in_ch, out_ch, 1, stride=2, padding=0)
        for conv in (self.conv1, self.conv2):
            # DroNet's he_normal initialisation of the block convolutions.
            nn.init.kaiming_normal_(conv.weight, nonlinearity="relu")
            if conv.bias is not None:
                nn.init.zeros_(conv.bias)

    def forward(self, x: Tensor) -> Tensor:
        y = self.conv1(F.relu(self.bn1(x)))
        y = self.conv2(F.relu(self.bn2(y)))
        return self.shortcut(x) + y


class SpatialPyramidPool(nn.Module):
    """Max-pooling into 1x1, 2x2 and 4x4 grids, concatenated level by level.

    Each level's ``(N, C, n, n)`` grid is flattened channel-major, as ``flatten(1)`` of
    ``AdaptiveMaxPool2d(n)`` would; :class:`WindowedSpatialPyramidPool` reproduces
    this order with fixed windows for export.
    """

    def __init__(self, levels: tuple[int, ...] = SPP_LEVELS) -> None:
        super().__init__()
        self.levels = list(levels)

    def forward(self, x: Tensor) -> Tensor:
        parts: list[Tensor] = []
        for n in self.levels:
            parts.append(F.adaptive_max_pool2d(x, n).flatten(1))
        return torch.cat(parts, dim=1)


class WindowedSpatialPyramidPool(nn.Module):
    """The same pooling as :class:`SpatialPyramidPool`, for one known feature-map size.

    ONNX has no adaptive pooling whose windows follow the input size, so the export
    spells the windows out: a level whose bins divide the map evenly is one MaxPool;
    an uneven level is pooled separably (rows, then columns) over sliced windows,
    which is exact because a max over a rectangle is a max of maxes.
    """

    def __init__(self, height: int, width: int, levels: tuple[int, ...] = SPP_LEVELS) -> None:
        super().__init__()
        self.height = height
        self.width = width
        self.levels = list(levels)
        self.row_windows = [adaptive_windows(height, n) for n in levels]
        self.col_windows = [adaptive_windows(width, n) for n in levels]

    def forward(self, x: Tensor) -> Tensor:
        # No size check here: under ONNX tracing it would be a constant; the export
        # builds one of these per resolution from feature_map_size().
        parts: list[Tensor] = []
        for n, rows, cols in zip(self.levels, self.row_windows, self.col_windows, strict=True):
            if n == 1:
                parts.append(torch.amax(x, dim=(2, 3)))
            elif self.height % n == 0 and self.width % n == 0:
                kernel = (self.height // n, self.width // n)
                parts.append(F.max_pool2d(x, kernel, kernel).flatten(1))
            else:
                by_rows = torch.cat([x[:, :, a:b, :].amax(2, keepdim=True) for a, b in rows], 2)
                grid = torch.cat([by_rows[:, :, :, a:b].amax(3, keepdim=True) for a, b in cols], 3)
                parts.append(grid.flatten(1))
        return torch.cat(parts, dim=1)


class DroNetSPP(nn.Module):
    """ResNet-8 (DroNet) + SPP; ``forward`` returns ``(steering_rad, collision_prob)``.

    Both outputs have shape ``(N, 1)``. ``collision_logit`` is available for training
    (a numerically stable BCE) through :meth:`forward_logits`.
    """

    def __init__(self, dropout: float = 0.5) -> None:
        super().__init__()
        # padding=2 keeps Keras' "same" output size (ceil(H/2)) for even inputs.
        self.stem = nn.Conv2d(1, STEM_FILTERS, 5, stride=2, padding=2)
        # Keras' MaxPooling2D default is "valid" padding: floor((H - 3) / 2) + 1.
        self.pool = nn.MaxPool2d(3, stride=2)
        chans = (STEM_FILTERS, *BLOCK_FILTERS)
        self.blocks = nn.Sequential(
            *[PreActResidualBlock(chans[i], chans[i + 1]) for i in range(len(BLOCK_FILTERS))]
        )
        self.spp: nn.Module = SpatialPyramidPool()
        self.dropout = nn.Dropout(dropout)
        self.steering = nn.Linear(SPP_FEATURES, 1)
        self.collision = nn.Linear(SPP_FEATURES, 1)

    def features(self, x: Tensor) -> Tensor:
        x = self.blocks(self.pool(self.stem(x)))
        # DroNet applies ReLU after Flatten; ReLU commutes with max-pooling, so doing it
        # before the SPP is the same function on fewer elements.
        return self.spp(F.relu(x))

    def forward_logits(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return self.heads(self.dropout(self.features(x)))

    def heads(self, f: Tensor) -> tuple[Tensor, Tensor]:
        """Steering and collision logit from the (dropped-out) SPP features, for
        training heads that read the same features (an auxiliary target)."""
        return self.steering(f), self.collision(f)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        steer, logit = self.forward_logits(x)
        return steer, torch.sigmoid(logit)


def feature_map_size(resolution_px: int) -> int:
    """Side of the last block's output for a square input of ``resolution_px``."""
    side = (resolution_px + 2 * 2 - 5) // 2 + 1  # stem
    side = (side - 3) // 2 + 1  # max-pool, valid
    for _ in BLOCK_FILTERS:
        side = (side + 2 - 3) // 2 + 1
    return side


def count_macs(resolution_px: int) -> int:
    """Multiply-accumulates of one forward pass (convolutions and the two heads).

    Pooling, BatchNorm, ReLU and additions are not multiply-adds and are left out, as
    is usual for MAC counts (and as the paper's Fig. 8 does).
    """
    macs = 0
    side = (resolution_px + 2 * 2 - 5) // 2 + 1
    macs += side * side * STEM_FILTERS * 1 * 5 * 5
    side = (side - 3) // 2 + 1
    in_ch = STEM_FILTERS
    for out_ch in BLOCK_FILTERS:
        side = (side + 2 - 3) // 2 + 1
        macs += side * side * out_ch * in_ch * 9  # conv1, stride 2
        macs += side * side * out_ch * out_ch * 9  # conv2
        macs += side * side * out_ch * in_ch  # 1x1 shortcut
        in_ch = out_ch
    macs += 2 * SPP_FEATURES
    return macs
