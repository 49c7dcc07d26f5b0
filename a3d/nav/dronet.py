"""The original DroNet (Loquercio et al., RA-L 2018) as its authors built it in Keras 2.

The same ResNet-8 trunk as :class:`a3d.nav.model.DroNetSPP`, with DroNet's own head: the
last block's ``7 x 7 x 128`` map flattened (6272 features), ReLU, dropout and two dense
layers. That head ties the model to one input size, 200 x 200 px, and this class exists
to serve the authors' published real-world weights (``a3d model import-dronet``).

Three details of Keras make a port differ from a plain PyTorch rebuild, and each is
handled here or at import (:mod:`train.nav.dronet_import`):

* Keras's ``"same"`` padding at stride 2 pads the bottom/right one more than the
  top/left when the padding is odd (TensorFlow's rule); PyTorch's ``padding=`` is
  symmetric. :class:`KerasSamePad` pads as TensorFlow does, for any input size;
* BatchNorm's epsilon is Keras's 1e-3, not PyTorch's 1e-5 (many of DroNet's channels
  have a moving variance of ~1e-36, where the epsilon is the whole denominator);
* kernels are stored HWIO and the flatten is channels-last (HWC): the import transposes
  the kernels and permutes the dense rows into this class's channel-major flatten.

Parameter names follow :class:`~a3d.nav.model.DroNetSPP` (``stem``, ``blocks.N.bn1`` ...),
so the trunk's state dict transfers into it key for key. Outputs are the project's:
steering in radians, right positive, and the collision probability.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from a3d.nav.model import BLOCK_FILTERS, STEM_FILTERS

DRONET_RESOLUTION_PX = 200
DRONET_FEATURE_SIDE = 7  # the last block's map at 200 px
DRONET_FEATURES = BLOCK_FILTERS[-1] * DRONET_FEATURE_SIDE * DRONET_FEATURE_SIDE
KERAS_BN_EPSILON = 1e-3


def keras_same_padding(size: int, kernel: int, stride: int) -> tuple[int, int]:
    """(before, after) padding of TensorFlow's ``"same"`` along one axis of ``size``.

    The output has ``ceil(size / stride)`` samples; the padding that needs, when odd,
    puts its extra pixel after (bottom/right).
    """
    out = (size + stride - 1) // stride
    total = max((out - 1) * stride + kernel - size, 0)
    return total // 2, total - total // 2


class KerasSamePad(nn.Module):
    """Zero padding as Keras's ``"same"`` would add before a ``kernel`` x ``kernel``
    convolution of ``stride``, worked out from the input's size on each call."""

    def __init__(self, kernel: int, stride: int) -> None:
        super().__init__()
        self.kernel = kernel
        self.stride = stride

    def forward(self, x: Tensor) -> Tensor:
        top, bottom = keras_same_padding(int(x.shape[2]), self.kernel, self.stride)
        left, right = keras_same_padding(int(x.shape[3]), self.kernel, self.stride)
        return F.pad(x, [left, right, top, bottom])


class KerasResidualBlock(nn.Module):
    """DroNet's residual block with Keras's padding and BatchNorm epsilon: BN -> ReLU ->
    conv3x3/2 -> BN -> ReLU -> conv3x3, plus a 1x1/2 convolution shortcut."""

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.bn1 = nn.BatchNorm2d(in_ch, eps=KERAS_BN_EPSILON)
        self.pad1 = KerasSamePad(3, 2)
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride=2, padding=0)
        self.bn2 = nn.BatchNorm2d(out_ch, eps=KERAS_BN_EPSILON)
        # Stride 1 and an odd kernel: "same" is symmetric, as PyTorch pads.
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, stride=1, padding=1)
        # A 1x1 kernel at stride 2 never needs padding ("same" pads 0 for any size).
        self.shortcut = nn.Conv2d(in_ch, out_ch, 1, stride=2, padding=0)

    def forward(self, x: Tensor) -> Tensor:
        y = self.conv1(self.pad1(F.relu(self.bn1(x))))
        y = self.conv2(F.relu(self.bn2(y)))
        return self.shortcut(x) + y


class DroNet(nn.Module):
    """DroNet's ResNet-8 and flatten-and-dense heads; ``(steering_rad, collision_prob)``,
    each ``(N, 1)``, for ``(N, 1, 200, 200)`` grayscale input in [0, 1]."""

    def __init__(self, dropout: float = 0.5) -> None:
        super().__init__()
        self.stem_pad = KerasSamePad(5, 2)
        self.stem = nn.Conv2d(1, STEM_FILTERS, 5, stride=2, padding=0)
        self.pool = nn.MaxPool2d(3, stride=2)  # Keras's MaxPooling2D: "valid"
        chans = (STEM_FILTERS, *BLOCK_FILTERS)
        self.blocks = nn.Sequential(
            *[KerasResidualBlock(chans[i], chans[i + 1]) for i in range(len(BLOCK_FILTERS))]
        )
        self.dropout = nn.Dropout(dropout)
        self.steering = nn.Linear(DRONET_FEATURES, 1)
        self.collision = nn.Linear(DRONET_FEATURES, 1)

    def trunk(self, x: Tensor) -> Tensor:
        """The last residual block's output, ``(N, 128, 7, 7)`` at 200 px."""
        return self.blocks(self.pool(self.stem(self.stem_pad(x))))

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        # Channel-major flatten; the import permuted the dense rows from Keras's HWC.
        f = self.dropout(F.relu(torch.flatten(self.trunk(x), 1)))
        return self.steering(f), torch.sigmoid(self.collision(f))


def count_dronet_macs(resolution_px: int = DRONET_RESOLUTION_PX) -> int:
    """Multiply-accumulates of one forward pass (convolutions and the two dense heads),
    counted as :func:`a3d.nav.model.count_macs` counts them."""
    side = (resolution_px + 1) // 2
    macs = side * side * STEM_FILTERS * 25
    side = (side - 3) // 2 + 1
    in_ch = STEM_FILTERS
    for out_ch in BLOCK_FILTERS:
        side = (side + 1) // 2
        macs += side * side * out_ch * (in_ch * 9 + out_ch * 9 + in_ch)
        in_ch = out_ch
    return macs + 2 * in_ch * side * side
