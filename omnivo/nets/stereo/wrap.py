"""Longitude wrap-around of ERP feature maps: the width axis (last) is circular on a full sphere.

Every spatial operation of the stereo network takes a ``wrap`` flag: with ``wrap`` the columns
left of column 0 are the last columns (circular padding), without it (a crop or a partial field of
view) they are zeros (convolutions) or copies of the edge (upsampling).  Rows (latitude) never wrap.
With ``wrap`` every layer commutes with a roll of the columns by a multiple of its stride, so the
network's output rolls with its input.

:class:`WrapConv2d` / :class:`WrapConv3d` are convolutions with this padding (forward ``(x, wrap)``);
:class:`WrapSequential` passes ``wrap`` on to the layers that take it.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

TWO_PI = 2.0 * math.pi
FULL_TURN_TOLERANCE = 0.5
"""A lonlat map spans the full circle when its column count times its longitude step is 2π within
this share of one step."""
NORM_GROUPS = 8
"""GroupNorm groups (or the channel count's largest divisor below it)."""


def pad_lon(x: torch.Tensor, pad: int, wrap: bool) -> torch.Tensor:
    """Pad the last axis of ``x`` (*, W) by ``pad`` columns each side: circular if ``wrap``, else zeros."""
    if pad == 0:
        return x
    if wrap:
        return torch.cat([x[..., -pad:], x, x[..., :pad]], dim=-1)
    return F.pad(x, (pad, pad))


def pad_lon_edge(x: torch.Tensor, pad: int, wrap: bool) -> torch.Tensor:
    """Like :func:`pad_lon` but replicating the edge columns when not ``wrap`` (for interpolation)."""
    if pad == 0 or wrap:
        return pad_lon(x, pad, wrap)
    return torch.cat([x[..., :1].expand(*x.shape[:-1], pad), x, x[..., -1:].expand(*x.shape[:-1], pad)], dim=-1)


def spans_full_longitude(lonlat: torch.Tensor) -> bool:
    """Whether a lonlat map (B, 2, H, W) (radians) covers all 360° of longitude (then columns wrap).

    Uses the first row of the first sample; all samples of a batch must share the longitudes' extent.
    """
    lon = lonlat[0, 0, 0].double()
    w = lon.numel()
    if w < 2:
        return False
    step = torch.remainder(lon[1:] - lon[:-1] + math.pi, TWO_PI) - math.pi
    mean_step = float(step.abs().mean())
    return abs(w * mean_step - TWO_PI) < FULL_TURN_TOLERANCE * mean_step


def upsample(x: torch.Tensor, factor: int, wrap: bool) -> torch.Tensor:
    """Bilinear (4D) / trilinear (5D) ×``factor`` upsampling (align_corners=False) with circular columns.

    With ``wrap`` one extra column each side makes the interpolation across the seam exact.
    """
    if factor == 1:
        return x
    mode = "bilinear" if x.ndim == 4 else "trilinear"
    y = F.interpolate(pad_lon_edge(x, 1, wrap), scale_factor=factor, mode=mode, align_corners=False)
    return y[..., factor:-factor]


def pool2x(x: torch.Tensor, wrap: bool) -> torch.Tensor:
    """3×3 average pooling with stride 2 of (B, C, H, W), circular in the columns when ``wrap``."""
    return F.avg_pool2d(pad_lon(x, 1, wrap), 3, stride=2, padding=(1, 0))


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm (per-sample statistics, no running buffers: train and eval behave alike)."""
    return nn.GroupNorm(math.gcd(NORM_GROUPS, channels), channels)


class LonAware:
    """Marker of modules whose forward takes ``(x, wrap)``."""


def _same_padding(kernel: int, stride: int) -> int:
    """Padding per side of a 'same' convolution (output = input / stride for sizes divisible by it)."""
    return (kernel - stride + 1) // 2 if stride > 1 else kernel // 2


class _WrapConv:
    """Shared forward of the wrapping convolutions: padding of the non-wrapping axes is the
    convolution's own (``padding`` attribute, zeros); the columns are padded here when wrapping."""

    def forward(self, x: torch.Tensor, wrap: bool = False) -> torch.Tensor:
        p = self.lon_pad
        if wrap and p:
            return self._conv(pad_lon(x, p, wrap), self.padding)
        return self._conv(x, self.padding[:-1] + (p,))


class WrapConv2d(_WrapConv, nn.Conv2d, LonAware):
    """'Same' 2D convolution: zero rows above/below, circular (``wrap``) or zero columns each side."""

    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1, bias: bool = True):
        p = _same_padding(kernel, stride)
        super().__init__(cin, cout, kernel, stride, padding=(p, 0), bias=bias)
        self.lon_pad = p

    def _conv(self, x: torch.Tensor, padding: tuple[int, ...]) -> torch.Tensor:
        return F.conv2d(x, self.weight, self.bias, self.stride, padding)


class WrapConv3d(_WrapConv, nn.Conv3d, LonAware):
    """'Same' 3D convolution of a cost volume (B, C, D, H, W): zero padding in D and H, circular in W."""

    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1, bias: bool = True):
        p = _same_padding(kernel, stride)
        super().__init__(cin, cout, kernel, stride, padding=(p, p, 0), bias=bias)
        self.lon_pad = p

    def _conv(self, x: torch.Tensor, padding: tuple[int, ...]) -> torch.Tensor:
        if x.device.type == "cpu" and x.dtype == torch.float32 and torch.backends.mkldnn.is_available():
            # torch's dispatch heuristic sends single-sample volumes with N·C·D·H ≤ 20480 (a 512×256
            # pair at inference) to its reference 3D kernel, ~10× slower than oneDNN's
            return torch.ops.aten.mkldnn_convolution(x, self.weight, self.bias, padding, self.stride,
                                                     self.dilation, self.groups)
        return F.conv3d(x, self.weight, self.bias, self.stride, padding)


class WrapSequential(nn.Sequential, LonAware):
    """``nn.Sequential`` whose forward takes ``(x, wrap)`` and hands ``wrap`` to :class:`LonAware` layers."""

    def forward(self, x: torch.Tensor, wrap: bool = False) -> torch.Tensor:
        for layer in self:
            x = layer(x, wrap) if isinstance(layer, LonAware) else layer(x)
        return x


def conv_norm_act(cin: int, cout: int, kernel: int = 3, stride: int = 1) -> WrapSequential:
    """WrapConv2d → GroupNorm → ReLU."""
    return WrapSequential(WrapConv2d(cin, cout, kernel, stride, bias=False), group_norm(cout), nn.ReLU(inplace=True))


class ResidualBlock(nn.Module, LonAware):
    """Two 3×3 conv-norm layers with a skip (a strided 1×1 projection when the shape changes)."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.body = WrapSequential(conv_norm_act(cin, cout, 3, stride), WrapConv2d(cout, cout, 3, bias=False),
                                   group_norm(cout))
        self.skip = None if cin == cout and stride == 1 else WrapSequential(
            WrapConv2d(cin, cout, 1, stride, bias=False), group_norm(cout))

    def forward(self, x: torch.Tensor, wrap: bool = False) -> torch.Tensor:
        skip = x if self.skip is None else self.skip(x, wrap)
        return F.relu(self.body(x, wrap) + skip)
