"""Refine a 3D–3D alignment in the stereo measurements' own space: disparities and directions.

The 3D–3D alignment (:mod:`omnivo.vo.alignment`) weights each point by a covariance built from its
own measured depth.  Depth noise grows with depth (σ_r ∝ r² for a disparity σ), so a point measured
too near gets too much weight, and the motion comes out short: 4.8 % at 0.6 px disparity noise in
``tools/alignment_scale_bias.py``.  Here the noise is where the stereo makes it, in the disparity,
with a σ that does not depend on the measured value, and the points' true depths are estimated with
the pose (a two-view bundle adjustment over each point's inverse depth, which stays well conditioned
for far points; it is eliminated by the Schur complement, so a Gauss-Newton step costs O(N)).

Per match i, with the keyframe's (dst) keypoint ray u_i taken as exact (a grid keypoint) and its
unknown inverse depth ρ_i, X_i = u_i / ρ_i in the dst frame and Y_i = T_dst_src⁻¹ X_i in the src frame:

    e_i = [ (d(X_i) − δ_dst,i) / σ_dst,i,                 the keyframe's disparity
            P_i · Y_i/|Y_i| / σ_dir,                      the matched ray's direction (2, tangent plane)
            (d(Y_i) − δ_src,i) / σ_src,i ]                the current frame's disparity

with d(·) the spherical disparity of a point (:func:`omnivo.geometry.spherical_stereo.point_disparity`),
δ the measured disparities and P_i an orthonormal basis of the plane across the measured ray.  The
robust kernel acts on each point's whitened norm s_i = |e_i|.  :func:`disparity_covariance` gives
the sandwich S⁻¹ B S⁻¹ of the reduced (pose-only) normal equations S and the scatter B of the points'
reduced gradients, in GTSAM's tangent convention; the tracker keeps the 3D–3D covariance instead
(:func:`refine_alignment`), so it does not compute it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from omnivo.geometry.poses import retract
from omnivo.geometry.spherical_stereo import point_disparity
from .alignment import AlignmentResult, robust_weights, solve
from .config import AlignmentConfig

STEP_TOL = 1e-12
"""Stop when the squared pose step is below this."""
MIN_DEPTH_M = 1e-3
"""Estimated depths are kept above this (a step never puts a point behind the camera)."""
MIN_INVERSE_DEPTH = 1e-6
"""Estimated inverse depths (1/m) are kept above this: a point may go as far as it likes, never behind."""


@dataclass
class StereoObservations:
    """Matched points as one stereo frame measured them.

    rays: (N, 3) unit rays; depth: (N,) m (the measured radial depth); disparity: (N,) rad;
    disparity_sigma: (N,) rad.
    """

    rays: np.ndarray
    depth: np.ndarray
    disparity: np.ndarray
    disparity_sigma: np.ndarray

    @classmethod
    def from_points(cls, points: np.ndarray, depth_sigma: np.ndarray, baseline: float) -> "StereoObservations":
        """From lifted points (N, 3) and their depth σ (N,) m (:mod:`omnivo.vo.lifting`'s σ_r = |∂r/∂d| σ_d,
        so σ_d = σ_r · |∂d/∂r|, exactly what the lifting started from)."""
        points = np.asarray(points, dtype=np.float64)
        r = np.linalg.norm(points, axis=-1)
        rays = points / r[..., None]
        d, grad = point_disparity(points, baseline)
        dd_dr = np.abs(np.einsum("...i,...i->...", grad, rays))
        return cls(rays, r, d, np.asarray(depth_sigma, dtype=np.float64) * dd_dr)


def tangent_bases(rays: np.ndarray) -> np.ndarray:
    """(N, 2, 3) orthonormal bases of the planes across unit rays (N, 3)."""
    helper = np.zeros_like(rays)
    helper[np.abs(rays[:, 0]) < 0.9, 0] = 1.0
    helper[np.abs(rays[:, 0]) >= 0.9, 1] = 1.0
    e1 = np.cross(rays, helper)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    return np.stack([e1, np.cross(rays, e1)], axis=1)


def _pose_rows(j: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """∂(j·Y)/∂(ω, v) (N, 6) for rows j (N, 3), Y = Rᵀ(X − t) and T_dst_src ← T · Exp(δ):
    ∂Y/∂ω = [Y]×, ∂Y/∂v = −I."""
    return np.concatenate([np.cross(j, Y), -j], axis=1)


def _linearise(T, rho, dst: StereoObservations, src: StereoObservations, P, sigma_dir, baseline):
    """Whitened residuals e (N, 4), pose Jacobians A (N, 4, 6) and inverse-depth Jacobians b (N, 4)."""
    R, t = T[:3, :3], T[:3, 3]
    X = dst.rays / rho[:, None]
    dX_drho = -X / rho[:, None]
    Y = (X - t) @ R
    dY_dr = dX_drho @ R
    d_dst, g_dst = point_disparity(X, baseline)
    d_src, g_src = point_disparity(Y, baseline)
    norm = np.linalg.norm(Y, axis=1)
    y = Y / norm[:, None]
    n = len(rho)
    e = np.empty((n, 4))
    A = np.zeros((n, 4, 6))
    b = np.empty((n, 4))
    e[:, 0] = (d_dst - dst.disparity) / dst.disparity_sigma
    b[:, 0] = np.einsum("ni,ni->n", g_dst, dX_drho) / dst.disparity_sigma
    e[:, 1:3] = np.einsum("nki,ni->nk", P, y) / sigma_dir[:, None]
    for k in (0, 1):  # ∂(P_k · y)/∂Y = P_k (I − y yᵀ) / |Y|
        j = (P[:, k] - np.einsum("ni,ni->n", P[:, k], y)[:, None] * y) / (norm * sigma_dir)[:, None]
        A[:, 1 + k] = _pose_rows(j, Y)
        b[:, 1 + k] = np.einsum("ni,ni->n", j, dY_dr)
    j = g_src / src.disparity_sigma[:, None]
    e[:, 3] = (d_src - src.disparity) / src.disparity_sigma
    A[:, 3] = _pose_rows(j, Y)
    b[:, 3] = np.einsum("ni,ni->n", j, dY_dr)
    return e, A, b


def _reduced_system(e, A, b, w):
    """The pose-only normal equations after eliminating each point's depth, and what recovers it.

    Returns (S (6, 6), g (6,), H_pr (N, 6), H_rr (N,), g_r (N,), per-point reduced gradients (N, 6))."""
    we = e * w[:, None]
    H_pp = np.einsum("nki,nkj->ij", A * w[:, None, None], A)
    H_pr = np.einsum("nki,nk->ni", A, b * w[:, None])
    H_rr = np.maximum(np.einsum("nk,nk->n", b, b) * w, 1e-300)
    g_p = np.einsum("nki,nk->ni", A, we)
    g_r = np.einsum("nk,nk->n", b, we)
    g_red = g_p - H_pr * (g_r / H_rr)[:, None]
    S = H_pp - (H_pr / H_rr[:, None]).T @ H_pr
    return S, g_red.sum(0), H_pr, H_rr, g_r, g_red


def refine_disparity(T_dst_src: np.ndarray, dst: StereoObservations, src: StereoObservations,
                     sigma_dir: np.ndarray, baseline: float, loss: str, scale: float, iterations: int):
    """Robust Gauss-Newton over the pose and the points' depths from an initial ``T_dst_src`` (4, 4).

    dst: the keyframe's observations (its rays exact); src: the current frame's; sigma_dir: (N,) rad,
    the σ of the matched rays' direction.  Returns (T_dst_src (4, 4), whitened residual norms (N,) at
    it, depths along the dst rays (N,) m).
    """
    T = np.array(T_dst_src, dtype=np.float64)
    rho = 1.0 / np.maximum(dst.depth, MIN_DEPTH_M)
    P = tangent_bases(src.rays)
    for _ in range(iterations):
        e, A, b = _linearise(T, rho, dst, src, P, sigma_dir, baseline)
        w = robust_weights(np.linalg.norm(e, axis=1), loss, scale)
        S, g, H_pr, H_rr, g_r, _ = _reduced_system(e, A, b, w)
        delta = -solve(S, g)
        rho = np.clip(rho - (g_r + H_pr @ delta) / H_rr, MIN_INVERSE_DEPTH, 1.0 / MIN_DEPTH_M)
        T = retract(T, delta)
        if float(delta @ delta) < STEP_TOL:
            break
    e, _, _ = _linearise(T, rho, dst, src, P, sigma_dir, baseline)
    return T, np.linalg.norm(e, axis=1), 1.0 / rho


def disparity_covariance(T_dst_src: np.ndarray, depth: np.ndarray, dst: StereoObservations,
                         src: StereoObservations, sigma_dir: np.ndarray, baseline: float, loss: str,
                         scale: float) -> np.ndarray:
    """The sandwich S⁻¹ B S⁻¹ (6, 6) of :func:`refine_disparity`'s solution (``T_dst_src``, the dst
    rays' ``depth`` (N,) m): S the reduced (pose-only) normal equations, B the scatter of the points'
    reduced gradients (× 3N / (3N − 6)), in GTSAM's tangent convention."""
    e, A, b = _linearise(T_dst_src, 1.0 / depth, dst, src, tangent_bases(src.rays), sigma_dir, baseline)
    S, _, _, _, _, g_red = _reduced_system(e, A, b, robust_weights(np.linalg.norm(e, axis=1), loss, scale))
    dof = 3 * len(depth)
    B = g_red.T @ g_red * (dof / max(dof - 6, 1))
    S_inv = np.linalg.inv(S)
    return S_inv @ B @ S_inv.T


def refine_alignment(res: AlignmentResult, points_dst: np.ndarray, depth_sigma_dst: np.ndarray,
                     points_src: np.ndarray, depth_sigma_src: np.ndarray, sigma_dir: float, baseline: float,
                     cfg: AlignmentConfig) -> AlignmentResult:
    """A successful :func:`omnivo.vo.alignment.align` result refined by :func:`refine_disparity` on
    its inliers.

    points_*: (N, 3) the aligned points (dst = the keyframe, whose rays are exact); depth_sigma_*:
    (N,) their σ_r (m); sigma_dir: the matched rays' direction σ (rad).  The inliers stay those of
    the 3D–3D alignment, and so does the covariance: the refinement's own sandwich is more confident
    than its errors (on indoor_s12 a median NEES of 24.7 against the 3D–3D covariance's 11.6 for the
    same edges), and the pose graph's weights and the loop gate are set for the 3D–3D one (with the
    refinement's own, no loop passed the gate on the indoor laps).  The pose and the RMS residual are
    the refinement's."""
    if not res.success:
        return res
    inl = res.inliers
    dst = StereoObservations.from_points(points_dst[inl], depth_sigma_dst[inl], baseline)
    src = StereoObservations.from_points(points_src[inl], depth_sigma_src[inl], baseline)
    T, s, _ = refine_disparity(res.T_dst_src, dst, src, np.full(len(dst.depth), sigma_dir), baseline,
                                  cfg.robust_loss, cfg.robust_scale, cfg.disparity_iterations)
    return AlignmentResult(T, res.covariance, inl, True, rmse_mahalanobis=float(np.sqrt(np.mean(s ** 2))))
