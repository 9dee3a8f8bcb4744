"""``refine``: the classical ``sgbm`` result refined by a small learned network (issue 19).

``omnivo stereo SEQ --stereo refine`` / ``omnivo run SEQ --stereo refine``; settings with ``--set``:
``checkpoint`` (an ``omnivo train --stage refine`` final.pt; default the bundled
``omnivo/nets/weights/refine.pt``), ``device`` (``auto``: the accelerator torch finds, else the CPU;
or a torch device string), ``min_depth`` (sgbm's nearest depth, m), ``keep_sgbm_px`` (see below).

Pipeline: sgbm (:class:`.sgbm.SgbmMatcher`, its evidence features too) → the network
(:mod:`omnivo.nets.refine`: bottom image, top image warped by the sgbm disparity, sgbm disparity,
validity, σ and evidence → a disparity residual and log σ at half resolution, bilinearly upsampled).
The residual also fills sgbm's holes, so every pixel of the rows sgbm covers (not within its
``polar_margin_deg`` of a pole) gets a disparity; it is clipped to [0, the row's ``min_depth``
disparity]. The uncertainty is the predicted σ = exp(log σ) in disparity px, the scale of the Laplace
error model it was trained with (the expected absolute error). Where the network moves a valid sgbm
disparity by less than ``keep_sgbm_px`` (:data:`KEEP_SGBM_PX`), sgbm's disparity and σ are kept. On a
CPU the network runs as a :class:`~omnivo.nets.refine.inference.FrozenNet` (traced once per image
size). A checkpoint trained with the normal prior (``model.normal_prior``, the ablation of issue 19)
also runs the bundled normal network on the bottom image of every pair. Depth comes from the disparity with the spherical-stereo geometry (:meth:`StereoResult.from_disparity`). The network (and torch) is loaded on
first use; a missing checkpoint is reported then, as a :class:`~omnivo.errors.ConfigError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry.erp import is_full_sphere, polar_angle_rows
from ..nets.runtime import AUTO_DEVICE, resolve_device
from .base import RigGeometry, StereoMatcher, StereoResult, config_where, register, require
from .sgbm import SgbmConfig, SgbmMatcher


KEEP_SGBM_PX = 0.3
"""Default of ``keep_sgbm_px``. At textured pixels — where the tracker's keypoints are — sgbm's
sub-pixel match (Gauss-Newton on the full-resolution images) is already precise, while the network's
correction, predicted at half resolution and upsampled bilinearly, carries that of neighbouring far or
low-texture pixels: at the keypoints of two outdoor renders it biased the depth by +0.9 and +1.3 %
(sgbm: −0.1, −1.0 %; ``tools/refine_keypoints.py``), and the odometry on ``sequences/sample`` and
outdoor_s13 was worse than with sgbm (RTE 0.95 / 2.96 mm against 0.71 / 2.05 mm). Keeping sgbm's value
where the correction is below 0.3 px (85–97 % of the keypoints) gave RTE within 2.1 % of sgbm's on the
six odometry sequences (``tools/refine_vo_sweep.py``, README) for +0.4 % held-out MAE."""


@dataclass(frozen=True)
class RefineBackendConfig:
    """Settings of the ``refine`` backend."""

    checkpoint: str | None = None
    """``omnivo train --stage refine`` final.pt; None = the bundled one."""
    device: str = AUTO_DEVICE
    """``auto`` (an accelerator if torch finds one, else CPU) or a torch device string."""
    min_depth: float = SgbmConfig.min_depth
    """Nearest depth (m) sgbm searches; the refined disparity is clipped to it too."""
    keep_sgbm_px: float = KEEP_SGBM_PX
    """Where the network moves a valid sgbm disparity by less than this (px), sgbm's disparity and σ
    are kept (0 = the network's everywhere); see :data:`KEEP_SGBM_PX`."""

    def __post_init__(self):
        require("refine", bool(self.device), "device", "must be a device name or 'auto'")
        require("refine", self.min_depth > 0, "min_depth", "must be > 0")
        require("refine", self.keep_sgbm_px >= 0, "keep_sgbm_px", "must be ≥ 0")


@dataclass
class RefineTables:
    """sgbm's tables of the rig, the rows' polar angles on the model's device, the row limits."""

    sgbm: Any
    theta: Any
    full_sphere: bool


@register("refine")
class RefineMatcher(StereoMatcher):
    """sgbm + the learned refinement (module docstring)."""

    Config = RefineBackendConfig
    overlaps_tracking = False  # torch keeps both cores busy, as for hos

    def __init__(self, config=None):
        super().__init__(config)
        self._sgbm = SgbmMatcher(SgbmConfig(min_depth=self.config.min_depth))
        self._model = None
        self._net = None  # the model's FrozenNet
        self._normal_model = None  # the normal prior's network, for checkpoints that take it

    @classmethod
    def weights_missing(cls) -> str | None:
        """Why the default config cannot run (no bundled checkpoint), or None when it can."""
        from omnivo.nets.refine.inference import bundled_checkpoint_missing

        return bundled_checkpoint_missing()

    @property
    def model(self):
        """The network (loaded from the checkpoint on first access)."""
        if self._model is None:
            from omnivo.nets.refine.inference import FrozenNet, load_refine_model

            device = resolve_device(self.config.device, f"{config_where('refine')}.device")
            self._model = load_refine_model(self.config.checkpoint, device)
            self._net = FrozenNet(self._model)
            if self._model.cfg.normal_prior:
                from omnivo.nets.normal.inference import load_normal_estimator

                self._normal_model = load_normal_estimator(None, device)
        return self._model

    def build_tables(self, rig: RigGeometry) -> RefineTables:
        import torch

        device = next(self.model.parameters()).device
        theta = torch.from_numpy(polar_angle_rows(rig.height, rig.fov_deg).astype(np.float32)).view(1, 1, -1, 1)
        return RefineTables(sgbm=self._sgbm.tables(rig), theta=theta.to(device),
                            full_sphere=is_full_sphere(rig.fov_deg))

    def match(self, top: np.ndarray, bottom: np.ndarray, rig: RigGeometry, tables: RefineTables) -> StereoResult:
        from omnivo.nets.refine.inference import normal_prior_maps, predict

        base, features = self._sgbm.match_with_features(top, bottom, rig, tables.sgbm)
        model = self.model  # loads the network and its FrozenNet on first use
        normals = None if self._normal_model is None else normal_prior_maps(self._normal_model, bottom, rig.fov_deg)
        disparity, sigma = predict(model, top, bottom, base.disparity, base.valid, base.uncertainty, features,
                                   tables.theta, tables.full_sphere, self._net, normals)
        full = tables.sgbm.scales[0]
        disparity = np.clip(disparity, 0.0, full.max_disp_rows)
        if self.config.keep_sgbm_px > 0:
            keep = base.valid & (np.abs(disparity - base.disparity) < self.config.keep_sgbm_px)
            disparity = np.where(keep, base.disparity, disparity)
            sigma = np.where(keep, base.uncertainty, sigma)
        valid = np.broadcast_to(full.rows_ok[:, None], disparity.shape)
        return StereoResult.from_disparity(disparity, sigma, valid, rig.baseline, rig.fov_deg)
