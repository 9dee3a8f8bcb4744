"""Direct photometric refinement of a relative pose on the ERP images (after the 3D–3D alignment).

The reference frame's strongest-gradient pixels (one per ``cell_px`` cell, off depth edges) are
lifted with its depth, ``X_i = r_i d_i``, and warped into the current frame's ERP image.  With the
pose ``T = T_ref_cur`` and an affine brightness change (gain a, bias b) the residual of pixel i is

    e_i = I_cur(π(T⁻¹ X_i)) − (a · I_ref,i + b),

whose σ combines the image noise σ_I (estimated from the residuals, robustly) and the reference
depth's σ_r moved into the image: ``σ_i² = σ_I² + (∇I · ∂π/∂r · σ_r)²``.  A Cauchy kernel on
``e_i / σ_i`` handles occlusions and specular or moving pixels.  Gauss-Newton on
``T · Exp(δ)``, δ = (ω, v) as in :mod:`omnivo.vo.alignment`, starts from the 3D–3D result; the
pose covariance is the robust M-estimator's sandwich, marginalised over (a, b).

Why: the 3D–3D alignment is limited by the matches (≈ 0.2 px, ``tools/match_precision.py``), while
here every used pixel is warped exactly through its depth, with no window model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from omnivo.geometry.bilinear import bilinear_taps
from omnivo.geometry.erp import is_full_sphere, point_to_pixel_jacobian, ray_grid
from omnivo.geometry.poses import invert, retract, rotation_angle
from .alignment import GN_STEP_TOL, influence_slope, robust_weights, sandwich_product, solve
from .config import PhotometricConfig
from .lifting import depth_sigma

NUM_PARAMS = 8
"""(ω, v, gain, bias)."""
MAD_TO_SIGMA = 1.4826
"""σ of a Gaussian from its median absolute deviation."""
ROBUST_LOSS = "cauchy"
LAT_MARGIN_DEG = 5.0
GAUSSIAN_RADIUS_SIGMAS = 4.0
"""OpenCV's Gaussian kernel for float images reaches 4σ from its centre."""
"""Pixels selected within ``max_abs_lat_deg`` are still used when the motion takes them this much
nearer the pole in the current frame."""


@dataclass
class PhotometricFrame:
    """A frame's side of the refinement.

    stack: (H, W, 3) float32 ERP maps (grey I, ∂I/∂u, ∂I/∂v) sampled when the frame is the target;
    points: (N, 3) selected pixels lifted with the frame's depth, rays: (N, 3) their unit rays,
    intensity: (N,) their grey values, depth_sigma: (N,) their σ_r (m), used when it is the reference;
    valid: (H, W) bool mask of the image (None = every pixel), used when it is the target;
    fov_deg: the image's field of view (None = full sphere).
    """

    stack: np.ndarray
    points: np.ndarray
    rays: np.ndarray
    intensity: np.ndarray
    depth_sigma: np.ndarray
    valid: np.ndarray | None = None
    fov_deg: tuple[float, float, float, float] | None = None

    @property
    def num_points(self) -> int:
        return len(self.points)


@dataclass
class PhotometricResult:
    """Outcome of :func:`refine`: T_dst_src (4, 4) = T_ref_cur, covariance (6, 6) in (ω, v) order,
    the pixels used, the brightness change and the image noise; ``success`` False keeps the caller's
    pose (``reason`` says why)."""

    T_dst_src: np.ndarray
    covariance: np.ndarray
    success: bool
    num_points: int = 0
    gain: float = 1.0
    bias: float = 0.0
    noise_grey: float = float("nan")
    reason: str = ""


def _grey_and_gradients(rgb: np.ndarray, blur_sigma_px: float, wrap: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(I, ∂I/∂u, ∂I/∂v), each (H, W) float32 contiguous, of :func:`image_stack`."""
    img = np.asarray(rgb)
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    grey = grey.astype(np.float32)
    if blur_sigma_px > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
    if wrap:
        gu = np.empty_like(grey)
        np.subtract(grey[:, 2:], grey[:, :-2], out=gu[:, 1:-1])
        gu[:, 1:-1] *= 0.5
        gu[:, 0] = 0.5 * (grey[:, 1] - grey[:, -1])
        gu[:, -1] = 0.5 * (grey[:, 0] - grey[:, -2])
    else:
        gu = np.gradient(grey, axis=1)
    gv = np.empty_like(grey)        # np.gradient along the rows: central inside, one-sided at the edges
    np.subtract(grey[2:], grey[:-2], out=gv[1:-1])
    gv[1:-1] /= 2.0
    gv[0], gv[-1] = grey[1] - grey[0], grey[-1] - grey[-2]
    return grey, gu, gv


def image_stack(rgb: np.ndarray, blur_sigma_px: float, wrap: bool) -> np.ndarray:
    """ERP image (H, W, 3) uint8 (or (H, W) grey) → (H, W, 3) float32 (I, ∂I/∂u, ∂I/∂v), grey in
    [0, 255] smoothed in float; central differences, wrapping around in u for a full sphere."""
    return cv2.merge(_grey_and_gradients(rgb, blur_sigma_px, wrap))


def _selection_score(gu, gv, depth, disparity, uncertainty, min_sigma_px: float, lat_ok,
                     cfg: PhotometricConfig) -> np.ndarray:
    """(H, W) float32 gradient magnitude where a pixel is usable (valid depth, off depth edges,
    gradient above the minimum, inside ``lat_ok``), 0 elsewhere; the disparity σ is ``uncertainty``
    floored at ``min_sigma_px``.  In place, on few full-size temporaries."""
    d = cv2.threshold(depth.astype(np.float32, copy=False), 0.0, 0.0, cv2.THRESH_TOZERO)[1]  # 0 where ≤ 0 or NaN
    kernel = np.ones((cfg.edge_window_px, cfg.edge_window_px), np.uint8)
    lo, hi = cv2.erode(d, kernel), cv2.dilate(d, kernel)
    allowed = np.maximum(uncertainty, min_sigma_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        allowed /= disparity                                   # σ_r / r ≈ σ_d / d (inf or nan where d = 0)
        allowed *= cfg.depth_noise_sigmas
        allowed += cfg.max_depth_spread
        allowed *= lo
        hi -= lo
        ok = hi <= allowed
    ok &= lo > 0
    ok &= lat_ok
    grad = cv2.magnitude(gu, gv)
    ok &= grad >= cfg.min_gradient
    grad *= ok
    return grad


def _best_per_cell(score: np.ndarray, cell: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of the highest positive score in each ``cell`` × ``cell`` block (H, W) → (K,), (K,)."""
    h, w = score.shape
    hc, wc = h // cell, w // cell
    blocks = score[:hc * cell, :wc * cell].reshape(hc, cell, wc, cell).transpose(0, 2, 1, 3).reshape(hc, wc, -1)
    best = blocks.argmax(-1)
    by, bx = np.nonzero(np.take_along_axis(blocks, best[..., None], -1)[..., 0] > 0)
    b = best[by, bx]
    return by * cell + b // cell, bx * cell + b % cell


def _shrink(valid: np.ndarray, margin_px: int, wrap: bool) -> np.ndarray:
    """(H, W) bool shrunk by ``margin_px`` pixels (the longitudes wrap around for a full sphere)."""
    if margin_px <= 0:
        return valid
    m = margin_px
    padded = np.pad(valid.astype(np.uint8), ((m, m), (m, m)), mode="edge")
    if wrap:
        padded[:, :m], padded[:, -m:] = padded[:, -2 * m:-m], padded[:, m:2 * m]
    eroded = cv2.erode(padded, np.ones((2 * m + 1, 2 * m + 1), np.uint8), borderType=cv2.BORDER_REPLICATE)
    return eroded[m:-m, m:-m].astype(bool)


def mask_margin_px(blur_sigma_px: float) -> int:
    """How far (pixels) a masked region reaches into the image stack: the smoothing kernel's radius
    (OpenCV's 4σ), one pixel of central difference and one of bilinear interpolation."""
    return int(math.ceil(GAUSSIAN_RADIUS_SIGMAS * blur_sigma_px)) + 2


class PixelTables:
    """Per-pixel lookup tables of an ERP size, built once: unit rays (H, W, 3), the pixels away from
    the poles (``lat_ok``, (H, W)) and the camera's mask (``valid``, (H, W) bool or None), shrunk by
    ``margin_px`` (``mask_margin_px``): no pixel is selected, and no warped pixel is used, where the
    stack saw the masked pixels."""

    def __init__(self, height: int, width: int, fov_deg, max_abs_lat_deg: float, valid: np.ndarray | None = None,
                 margin_px: int = 0):
        self.shape = (height, width)
        self.rays = ray_grid(height, width, fov_deg)
        self.valid = None
        if valid is not None:
            self.valid = _shrink(np.asarray(valid, dtype=bool), margin_px, is_full_sphere(fov_deg))
        self.lat_ok = np.abs(self.rays[..., 1]) <= math.sin(math.radians(max_abs_lat_deg))
        if self.valid is not None:
            self.lat_ok = self.lat_ok & self.valid


def prepare_frame(rgb: np.ndarray, stereo, rig, cfg: PhotometricConfig, min_disparity_sigma_px: float = 0.0,
                  tables: PixelTables | None = None) -> PhotometricFrame:
    """The image stack and the selected, lifted pixels of one frame.

    rgb: (H, W, 3) bottom image; stereo: its :class:`~omnivo.stereo.StereoResult`; rig: the
    :class:`~omnivo.geometry.rig.Rig` (``baseline``, ``fov_deg``); tables: the image size's
    :class:`PixelTables` (built here when None; the rig's mask is the caller's to put in).
    """
    baseline, fov_deg = rig.baseline, rig.fov_deg
    grey, gu, gv = _grey_and_gradients(rgb, cfg.blur_sigma_px, is_full_sphere(fov_deg))
    stack = cv2.merge((grey, gu, gv))
    h, w = stack.shape[:2]
    if tables is None or tables.shape != (h, w):
        tables = PixelTables(h, w, fov_deg, cfg.max_abs_lat_deg)
    score = _selection_score(gu, gv, stereo.depth, stereo.disparity, stereo.uncertainty, min_disparity_sigma_px,
                             tables.lat_ok, cfg)
    rows, cols = _best_per_cell(score, cfg.cell_px)
    if cfg.max_points and len(rows) > cfg.max_points:
        best = np.argpartition(-score[rows, cols], cfg.max_points - 1)[:cfg.max_points]
        rows, cols = rows[best], cols[best]
    rays = tables.rays[rows, cols]
    r = stereo.depth[rows, cols].astype(np.float64)
    sig_d = np.maximum(stereo.uncertainty[rows, cols], min_disparity_sigma_px).astype(np.float64)
    s_r = depth_sigma(rays, r, sig_d, baseline, h, fov_deg)
    keep = np.isfinite(s_r)
    rays, r, s_r = rays[keep], r[keep], s_r[keep]
    return PhotometricFrame(stack, rays * r[:, None], rays, stack[rows[keep], cols[keep], 0].astype(np.float64), s_r,
                            tables.valid, fov_deg)


def _linearise(T, gain, bias, ref: PhotometricFrame, cur: PhotometricFrame, fov_deg, wrap, max_lat):
    """Residuals e (n,), Jacobians J (n, 8) and the depth term's ∂e/∂r (n,) of the pixels that land
    inside the target image, off its mask (their indices: (n,))."""
    stack = cur.stack
    R, t = T[:3, :3], T[:3, 3]
    Y = (ref.points - t) @ R                       # T⁻¹ X in the current frame
    h, w = stack.shape[:2]
    u, v, Jpi = point_to_pixel_jacobian(Y, w, h, fov_deg)
    taps = bilinear_taps(u, v, h, w, wrap=wrap)   # rows must lie in [0, H − 1]
    vals, inside = taps.interpolate(stack), taps.inside
    lat_ok = Y[:, 1] ** 2 <= math.sin(max_lat) ** 2 * np.einsum("ni,ni->n", Y, Y)
    if cur.valid is not None:
        rows = np.clip(np.rint(v), 0, h - 1).astype(np.intp)
        cols = np.rint(u).astype(np.intp) % w
        lat_ok &= cur.valid[rows, cols]
    idx = np.nonzero(inside & lat_ok)[0]
    vals, Jpi, Y = vals[idx], Jpi[idx], Y[idx]
    gJ = vals[:, 1:2] * Jpi[:, 0] + vals[:, 2:3] * Jpi[:, 1]   # ∂I/∂Y (n, 3)
    J = np.empty((len(idx), NUM_PARAMS))
    # Y(δ) ≈ Y + [Y]× ω − v, and gJ [Y]× = gJ × Y
    J[:, 0] = gJ[:, 1] * Y[:, 2] - gJ[:, 2] * Y[:, 1]
    J[:, 1] = gJ[:, 2] * Y[:, 0] - gJ[:, 0] * Y[:, 2]
    J[:, 2] = gJ[:, 0] * Y[:, 1] - gJ[:, 1] * Y[:, 0]
    J[:, 3:6] = -gJ
    J[:, 6] = -ref.intensity[idx]
    J[:, 7] = -1.0
    e = vals[:, 0] - (gain * ref.intensity[idx] + bias)
    de_dr = np.einsum("nj,nj->n", gJ, ref.rays[idx] @ R)     # ∂Y/∂r = Rᵀ d
    return e, J, de_dr, idx


def _whiten(e, J, de_dr, depth_sigma, cfg: PhotometricConfig):
    """Normalised residuals z (n,), Jacobians J / σ (n, 8) and the image noise σ_I."""
    noise = max(MAD_TO_SIGMA * float(np.median(np.abs(e))), cfg.min_noise_grey)   # e is centred by the bias
    sigma = np.sqrt(noise ** 2 + (de_dr * depth_sigma) ** 2)
    return e / sigma, J / sigma[:, None], noise


def _sandwich(z, Jz, scale: float) -> np.ndarray:
    """A⁻¹ B A⁻¹ (8, 8) of the robust M-estimator on normalised scalar residuals."""
    s = np.abs(z)
    w = robust_weights(s, ROBUST_LOSS, scale)
    H = (Jz * w[:, None]).T @ Jz
    A = (Jz * influence_slope(s, ROBUST_LOSS, scale)[:, None]).T @ Jz
    n = len(z)
    B = (Jz * ((w * z) ** 2)[:, None]).T @ Jz * (n / max(n - NUM_PARAMS, 1))
    return sandwich_product(A, B, H)


def _tangent(T0: np.ndarray, T: np.ndarray) -> np.ndarray:
    """δ = (ω, v) with T = T0 · Exp(δ) (to first order in the translation part), (6,); the rotation
    vector in closed form rather than with ``geometry.poses.log_so3`` (scipy: 0.2 ms a call, once per
    iteration; the corrections are small, far from θ = π)."""
    D = invert(T0) @ T
    R = D[:3, :3]
    theta = math.acos(min(1.0, max(-1.0, 0.5 * (np.trace(R) - 1.0))))
    scale = 0.5 if theta < 1e-8 else 0.5 * theta / math.sin(theta)
    omega = scale * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return np.concatenate([omega, D[:3, 3]])


def refine(ref: PhotometricFrame, cur: PhotometricFrame, T_ref_cur_init: np.ndarray,
           cfg: PhotometricConfig = PhotometricConfig(), prior_covariance: np.ndarray | None = None) -> PhotometricResult:
    """Refine ``T_ref_cur`` (4, 4) from the reference frame's pixels warped into the current image.

    prior_covariance: (6, 6) covariance of ``T_ref_cur_init`` (the 3D–3D alignment's): the
    refinement then minimises the photometric cost plus that prior, so both measurements are
    fused, and the returned covariance is the fused one; None = the photometric cost alone.
    """
    T0 = np.asarray(T_ref_cur_init, dtype=np.float64)
    fov_deg = cur.fov_deg
    fail = PhotometricResult(T0, np.full((6, 6), np.nan), False)
    wrap, max_lat = is_full_sphere(fov_deg), math.radians(cfg.max_abs_lat_deg + LAT_MARGIN_DEG)
    P = None
    if prior_covariance is not None and np.all(np.isfinite(prior_covariance)):
        P = np.linalg.inv(prior_covariance)
    T, gain, bias = T0.copy(), 1.0, 0.0
    for _ in range(cfg.iterations):
        e, J, de_dr, idx = _linearise(T, gain, bias, ref, cur, fov_deg, wrap, max_lat)
        if len(idx) < cfg.min_points:
            fail.reason = f"{len(idx)} pixels in view < {cfg.min_points}"
            return fail
        z, Jz, noise = _whiten(e, J, de_dr, ref.depth_sigma[idx], cfg)
        wz = robust_weights(np.abs(z), ROBUST_LOSS, cfg.robust_scale)[:, None] * Jz
        H, g = wz.T @ Jz / cfg.covariance_scale, wz.T @ z / cfg.covariance_scale
        if P is not None:
            H[:6, :6] += P
            g[:6] += P @ _tangent(T0, T)
        delta = -solve(H, g)
        T = retract(T, delta[:6])
        gain, bias = gain + delta[6], bias + delta[7]
        if float(delta[:6] @ delta[:6]) < GN_STEP_TOL:
            break
    # the covariance is that of the last linearisation, taken before the last step (not re-linearised
    # at the final pose: one step from the 3D-3D result is a fraction of a pixel)
    D = invert(T0) @ T
    dt, dr = float(np.linalg.norm(D[:3, 3])), math.degrees(float(rotation_angle(D[:3, :3])))
    if dt > cfg.max_correction_m or dr > cfg.max_correction_deg:
        fail.reason = f"moved {dt * 100:.1f} cm / {dr:.2f} deg from the 3D-3D alignment"
        return fail
    cov = _sandwich(z, Jz, cfg.robust_scale)[:6, :6] * cfg.covariance_scale
    if P is not None:
        cov = np.linalg.inv(np.linalg.inv(cov) + P)
    return PhotometricResult(T, cov, True, len(idx), float(gain), float(bias), noise)
