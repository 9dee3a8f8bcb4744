"""3D–3D rigid alignment: RANSAC over 3-point Kabsch, then robust weighted least squares on SE(3).

Notation: ``points_src`` (the current frame) are mapped onto ``points_dst`` (the keyframe) by
``T_dst_src``: ``q ≈ R p + t``.  Each point has a 3×3 covariance (large along its viewing ray, see
:mod:`omnivo.vo.lifting`); the residual ``e = q − (R p + t)`` has covariance
``C = Σ_q + R Σ_p Rᵀ`` and is measured in Mahalanobis units ``s = √(eᵀ C⁻¹ e)``.

The pose covariance (6×6) is by default the robust M-estimator's sandwich A⁻¹ B A⁻¹
(:func:`sandwich_covariance`: consistent for any kernel width, and it follows the residuals actually
seen), or with ``covariance: hessian`` H⁻¹ of the final weighted normal equations, scaled up by the
a-posteriori variance factor when the residuals are larger than the point covariances predict
(``scale_covariance``); it is expressed like GTSAM's ``Pose3`` tangent space: the true transform is
``T̂ · Exp(δ)`` with ``δ = (ω, v)``, rotation first, so it can be handed to ``BetweenFactorPose3``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from omnivo.geometry.poses import make_pose, retract, skew
from .config import AlignmentConfig

MIN_SAMPLE_AREA = 1e-4
"""Minimum triangle area (m²) of a RANSAC sample (smaller = degenerate, skipped)."""
MIN_POINTS = 3
"""A rigid transform needs three non-collinear points."""
GN_STEP_TOL = 1e-10
"""Gauss-Newton stops when the squared step norm is below this."""


@dataclass
class AlignmentResult:
    """Outcome of :func:`align`.

    T_dst_src: (4, 4); covariance: (6, 6) in (ω, v) order (``T_true = T̂ · Exp(δ)``);
    inliers: (N,) bool; ``success`` False when fewer than ``min_inliers`` inliers were found
    (``reason`` says why; T is then the initial guess).
    """

    T_dst_src: np.ndarray
    covariance: np.ndarray
    inliers: np.ndarray
    success: bool
    reason: str = ""
    rmse_mahalanobis: float = float("nan")

    @property
    def num_inliers(self) -> int:
        return int(self.inliers.sum())


def kabsch(points_src: np.ndarray, points_dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-squares rigid transform mapping ``points_src`` onto ``points_dst`` (batched).

    points_src, points_dst: (*, N, 3); weights: (*, N) or None.  Returns T_dst_src: (*, 4, 4)
    (a proper rotation, det = +1).
    """
    p = np.asarray(points_src, dtype=np.float64)
    q = np.asarray(points_dst, dtype=np.float64)
    w = np.ones(p.shape[:-1]) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / np.sum(w, axis=-1, keepdims=True)
    p_bar = np.einsum("...n,...ni->...i", w, p)
    q_bar = np.einsum("...n,...ni->...i", w, q)
    H = np.einsum("...n,...ni,...nj->...ij", w, p - p_bar[..., None, :], q - q_bar[..., None, :])
    U, _, Vt = np.linalg.svd(H)
    V = np.swapaxes(Vt, -1, -2)
    d = np.sign(np.linalg.det(V @ np.swapaxes(U, -1, -2)))
    D = np.zeros(H.shape)
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = np.where(d == 0, 1.0, d)
    R = V @ D @ np.swapaxes(U, -1, -2)
    t = q_bar - np.einsum("...ij,...j->...i", R, p_bar)
    return make_pose(R, t)


_ADJUGATE = tuple(np.array(i) for i in ([4, 2, 1, 0, 1, 0], [8, 5, 5, 8, 2, 4],
                                            [5, 1, 2, 2, 0, 1], [5, 8, 4, 2, 5, 1]))
"""Flat (row-major 3×3) indices a, b, c, d of the six distinct adjugate entries a·b − c·d of a
symmetric matrix, in the order (0,0), (0,1), (0,2), (1,1), (1,2), (2,2)."""
_SYMMETRIC = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])
"""The 3×3 entries (row-major) from those six."""


def inv_sym3(C: np.ndarray) -> np.ndarray:
    """Inverses of symmetric positive definite 3×3 matrices (N, 3, 3) by the adjugate (vectorised)."""
    flat = C.reshape(-1, 9)
    a, b, c, d = _ADJUGATE
    adj = flat[:, a] * flat[:, b] - flat[:, c] * flat[:, d]
    det = flat[:, 0] * adj[:, 0] + flat[:, 1] * adj[:, 1] + flat[:, 2] * adj[:, 2]
    return (adj / det[:, None])[:, _SYMMETRIC].reshape(-1, 3, 3)


def rotate_covariances(R: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """R Σ Rᵀ for symmetric covariances (N, 3, 3) and one rotation (3, 3) → (N, 3, 3), as two
    (3N, 3) × (3, 3) products (several times faster than the stacked ``R @ cov @ R.T``)."""
    Y = (cov.reshape(-1, 3) @ R.T).reshape(-1, 3, 3)          # Σ Rᵀ, whose transpose is R Σ
    return (Y.transpose(0, 2, 1).reshape(-1, 3) @ R.T).reshape(-1, 3, 3)


def residual_information(cov_src: np.ndarray, cov_dst: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Information matrices (N, 3, 3) of residuals ``q − (R p + t)``: ``(Σ_q + R Σ_p Rᵀ)⁻¹``."""
    return inv_sym3(cov_dst + rotate_covariances(R, cov_src))


def _quadratic_form(e: np.ndarray, W: np.ndarray) -> np.ndarray:
    """eᵀ W e for residuals e: (*, N, 3) and symmetric W: (N, 3, 3) → (*, N) (elementwise, fast)."""
    e0, e1, e2 = e[..., 0], e[..., 1], e[..., 2]
    return (W[:, 0, 0] * e0 * e0 + W[:, 1, 1] * e1 * e1 + W[:, 2, 2] * e2 * e2
            + 2.0 * (W[:, 0, 1] * e0 * e1 + W[:, 0, 2] * e0 * e2 + W[:, 1, 2] * e1 * e2))


def mahalanobis_sq(T_dst_src: np.ndarray, points_src: np.ndarray, points_dst: np.ndarray,
                   information: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis residuals for transforms T: (*, 4, 4) → (*, N)."""
    T = np.asarray(T_dst_src)
    e = points_dst - (points_src @ np.swapaxes(T[..., :3, :3], -1, -2) + T[..., None, :3, 3])
    return _quadratic_form(e, information)


def robust_weights(s: np.ndarray, loss: str, scale: float) -> np.ndarray:
    """IRLS weights of a robust loss on residual norms ``s`` (Mahalanobis units), (*) → (*)."""
    if loss == "huber":
        return np.where(s <= scale, 1.0, scale / np.maximum(s, 1e-12))
    if loss == "cauchy":
        return 1.0 / (1.0 + (s / scale) ** 2)
    if loss == "none":
        return np.ones_like(s)
    raise ValueError(f"unknown robust loss '{loss}' (huber, cauchy, none)")


def influence_slope(s: np.ndarray, loss: str, scale: float) -> np.ndarray:
    """ψ'(s) = ρ''(s) of a robust loss at residual norms ``s`` (the weights are ψ(s) / s), (*) → (*)."""
    if loss == "huber":
        return np.where(s <= scale, 1.0, 0.0)
    if loss == "cauchy":
        u = (s / scale) ** 2
        return (1.0 - u) / (1.0 + u) ** 2
    if loss == "none":
        return np.ones_like(s)
    raise ValueError(f"unknown robust loss '{loss}' (huber, cauchy, none)")


def _ransac_iterations_needed(inlier_ratio: float, confidence: float) -> float:
    good = inlier_ratio ** MIN_POINTS
    if good <= 0.0:
        return np.inf
    if good >= 1.0:
        return 1.0
    return np.log(1.0 - confidence) / np.log(1.0 - good)


def ransac_kabsch(points_src: np.ndarray, points_dst: np.ndarray, information: np.ndarray,
                  cfg: AlignmentConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC over minimal 3-point Kabsch hypotheses, scored by Mahalanobis inlier count.

    points_*: (N, 3); information: (N, 3, 3) residual information (see :func:`residual_information`).
    Returns (T_dst_src (4, 4), inliers (N,) bool) of the best hypothesis.
    """
    n = len(points_src)
    batch = max(1, min(cfg.ransac_iterations, 50))
    best_T, best_inl, best_count = np.eye(4), np.zeros(n, bool), -1
    done = 0
    while done < cfg.ransac_iterations:
        idx = np.argpartition(rng.random((batch, n)), MIN_POINTS, axis=1)[:, :MIN_POINTS]  # 3 distinct
        p, q = points_src[idx], points_dst[idx]
        area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=-1)
        ok = area > MIN_SAMPLE_AREA
        done += batch
        if not ok.any():
            continue
        T = kabsch(p[ok], q[ok])
        inl = mahalanobis_sq(T, points_src, points_dst, information) < cfg.inlier_chi2
        counts = inl.sum(axis=1)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_T, best_inl, best_count = T[k], inl[k], int(counts[k])
        if done >= _ransac_iterations_needed(best_count / n, cfg.ransac_confidence):
            break
    return best_T, best_inl


def _jacobian_basis(p):
    """[[p]×, −I] (N, 3, 6) of points p (N, 3): the Jacobian of :func:`_jacobian` is R times it."""
    K = np.zeros(p.shape[:1] + (3, 6))
    K[:, :, :3] = skew(p)
    K[:, [0, 1, 2], [3, 4, 5]] = -1.0
    return K


def _jacobian(T, p, basis=None):
    """∂(R p + t)/∂(ω, v) for the right perturbation T · Exp(δ): (N, 3, 6) (``basis``: the points'
    :func:`_jacobian_basis`, when at hand)."""
    K = _jacobian_basis(p) if basis is None else basis
    J = T[:3, :3] @ K.transpose(1, 0, 2).reshape(3, -1)   # one (3, 3) × (3, 6N) product
    return J.reshape(3, -1, 6).transpose(1, 0, 2)


def _residuals(T, p, q, cov_p, cov_q):
    """(residuals e (N, 3), their information W (N, 3, 3), Mahalanobis norms s (N,))."""
    W = residual_information(cov_p, cov_q, T[:3, :3])
    e = q - (p @ T[:3, :3].T + T[:3, 3])
    return e, W, np.sqrt(np.maximum(_quadratic_form(e, W), 0.0))


def _weighted_hessian(J, W, w):
    """Σ Jᵀ (w W) J of Jacobians J (N, 3, 6), informations W (N, 3, 3) and weights w (N,) → ((6, 6),
    the weighted (w W) J (N, 3, 6))."""
    WJ = (W * w[:, None, None]) @ J
    return J.reshape(-1, 6).T @ WJ.reshape(-1, 6), WJ


def _normal_equations(T, p, q, cov_p, cov_q, loss, scale, basis=None):
    e, W, s = _residuals(T, p, q, cov_p, cov_q)
    H, WJ = _weighted_hessian(_jacobian(T, p, basis), W, robust_weights(s, loss, scale))
    g = WJ.reshape(-1, 6).T @ e.reshape(-1)
    return H, g, s


def sandwich_covariance(T, p, q, cov_p, cov_q, loss: str, scale: float) -> np.ndarray:
    """The robust M-estimator's pose covariance A⁻¹ B A⁻¹ at the solution T (6, 6).

    With ρ(s) on the Mahalanobis norm s = √(eᵀWe) and the weight w = ψ(s)/s: the exact Hessian of
    Σ ρ is A = Σ Jᵀ [w W + (ψ'(s) − w) (We)(We)ᵀ / s²] J and the gradients' scatter is
    B = Σ w² Jᵀ (We)(We)ᵀ J (× 3N / (3N − 6)).  Unlike H⁻¹ of the weighted normal equations it does
    not depend on the kernel's width for correct point covariances, and it grows with the residuals
    actually seen.  Falls back to H⁻¹ B H⁻¹ (the weighted normal equations as A) where A is not
    positive definite (a redescending kernel with many residuals beyond its width).
    """
    e, W, s = _residuals(T, p, q, cov_p, cov_q)
    return _sandwich(e, W, s, _jacobian(T, p), loss, scale)


def _sandwich(e, W, s, J, loss: str, scale: float) -> np.ndarray:
    """:func:`sandwich_covariance` from the residuals e, informations W, norms s and Jacobians J."""
    w = robust_weights(s, loss, scale)
    We = np.einsum("nij,nj->ni", W, e)
    JtWe = np.einsum("nki,nk->ni", J, We)  # (N, 6)
    H, _ = _weighted_hessian(J, W, w)
    curv = (influence_slope(s, loss, scale) - w) / np.maximum(s * s, 1e-300)
    A = H + (JtWe * curv[:, None]).T @ JtWe
    dof = 3 * len(s)
    B = (JtWe * (w * w)[:, None]).T @ JtWe * (dof / max(dof - 6, 1))
    return sandwich_product(A, B, H)


def solve(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """x with H x = g for one small system (k, k), (k,): LAPACK's ``gesv`` as ``np.linalg.solve``
    (the same numbers) without its per-call checks (4 against 17 µs; a Gauss-Newton step is one).
    LinAlgError for a singular H."""
    _, _, x, info = lapack.dgesv(H, g)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return x


def sandwich_product(A: np.ndarray, B: np.ndarray, H: np.ndarray) -> np.ndarray:
    """A⁻¹ B A⁻¹ᵀ of an M-estimator (A the exact Hessian of the robust cost, B the gradients'
    scatter), with the weighted normal equations H as A where A is not positive definite (a
    redescending kernel with many residuals beyond its width).  (k, k) each → (k, k)."""
    if np.linalg.eigvalsh(0.5 * (A + A.T))[0] <= 1e-9 * np.trace(H):
        A = H
    A_inv = np.linalg.inv(A)
    return A_inv @ B @ A_inv.T


def gauss_newton_se3(points_src, points_dst, cov_src, cov_dst, T_init, cfg: AlignmentConfig,
                     step_tol: float = GN_STEP_TOL) -> np.ndarray:
    """The pose T_dst_src (4, 4) of :func:`refine_se3`'s robust weighted Gauss-Newton from ``T_init``,
    without the covariance: until the squared step norm is below ``step_tol`` or ``cfg.iterations``."""
    T = np.array(T_init, dtype=np.float64)
    basis = _jacobian_basis(points_src)
    for _ in range(cfg.iterations):
        H, g, _ = _normal_equations(T, points_src, points_dst, cov_src, cov_dst,
                                    cfg.robust_loss, cfg.robust_scale, basis)
        delta = -solve(H, g)
        T = retract(T, delta)
        if float(delta @ delta) < step_tol:
            break
    return T


def refine_se3(points_src, points_dst, cov_src, cov_dst, T_init, cfg: AlignmentConfig):
    """Robust weighted Gauss-Newton on SE(3) from ``T_init`` (all points are used, with weights).

    Returns (T_dst_src (4, 4), covariance (6, 6), mahalanobis residual norms (N,)).
    The covariance follows ``cfg.covariance``: ``sandwich`` (:func:`sandwich_covariance`) or
    ``hessian``, H⁻¹ of the final weighted normal equations.
    """
    T = gauss_newton_se3(points_src, points_dst, cov_src, cov_dst, T_init, cfg)
    e, W, s = _residuals(T, points_src, points_dst, cov_src, cov_dst)
    J = _jacobian(T, points_src)
    if cfg.covariance == "sandwich":
        cov = _sandwich(e, W, s, J, cfg.robust_loss, cfg.robust_scale)
    elif cfg.covariance == "hessian":
        cov = np.linalg.inv(_weighted_hessian(J, W, robust_weights(s, cfg.robust_loss, cfg.robust_scale))[0])
    else:
        raise ValueError(f"unknown alignment covariance '{cfg.covariance}' (sandwich, hessian)")
    return T, cov, s


def align(points_src: np.ndarray, points_dst: np.ndarray, cov_src: np.ndarray, cov_dst: np.ndarray,
          cfg: AlignmentConfig = AlignmentConfig(), T_init: np.ndarray | None = None,
          rng: np.random.Generator | None = None) -> AlignmentResult:
    """Estimate ``T_dst_src`` from matched 3D points with per-point covariances.

    points_src, points_dst: (N, 3); cov_src, cov_dst: (N, 3, 3); T_init: (4, 4) prediction (its
    rotation is used to combine the covariances while scoring hypotheses; identity if None).
    """
    p = np.asarray(points_src, dtype=np.float64)
    q = np.asarray(points_dst, dtype=np.float64)
    T0 = np.eye(4) if T_init is None else np.asarray(T_init, dtype=np.float64)
    n = len(p)
    fail = AlignmentResult(T0, np.full((6, 6), np.nan), np.zeros(n, bool), False)
    if n < max(cfg.min_inliers, MIN_POINTS):
        fail.reason = f"{n} matches < {max(cfg.min_inliers, MIN_POINTS)}"
        return fail
    rng = np.random.default_rng(cfg.seed) if rng is None else rng
    if cfg.weighting == "uniform":  # the ablation: every point alike, plain point-to-point distances
        cov_src = cov_dst = np.broadcast_to(np.eye(3) * cfg.uniform_sigma_m ** 2, (n, 3, 3))
    elif cfg.weighting != "covariance":
        raise ValueError(f"unknown alignment weighting '{cfg.weighting}' (covariance, uniform)")
    info = residual_information(cov_src, cov_dst, T0[:3, :3])
    T, inl = ransac_kabsch(p, q, info, cfg, rng)
    if inl.sum() < cfg.min_inliers:
        fail.reason = f"RANSAC found {int(inl.sum())} inliers < {cfg.min_inliers}"
        return fail
    for final in (False, True):  # refine on the inliers, re-classify with the refined pose, refine again
        if final:
            T, cov, s = refine_se3(p[inl], q[inl], cov_src[inl], cov_dst[inl], T, cfg)
        else:  # only its pose is used
            T = gauss_newton_se3(p[inl], q[inl], cov_src[inl], cov_dst[inl], T, cfg)
        info = residual_information(cov_src, cov_dst, T[:3, :3])
        inl = mahalanobis_sq(T, p, q, info) < cfg.inlier_chi2
        if inl.sum() < cfg.min_inliers:
            fail.reason = f"{int(inl.sum())} inliers after refinement < {cfg.min_inliers}"
            return fail
    rmse = float(np.sqrt(np.mean(s ** 2)))
    if cfg.scale_covariance and cfg.covariance == "hessian":
        cov = cov * max(1.0, variance_factor(s, cfg))
    return AlignmentResult(T, cov, inl, True, rmse_mahalanobis=rmse)


def variance_factor(s: np.ndarray, cfg: AlignmentConfig) -> float:
    """A-posteriori variance factor σ₀² = Σ w·s² / (3N − 6) of robust-weighted Mahalanobis
    residuals s (N,): ≈ 1 when the point covariances describe the errors, larger when the matches
    are worse than assumed (e.g. across a long keyframe baseline)."""
    w = robust_weights(s, cfg.robust_loss, cfg.robust_scale)
    dof = max(3 * len(s) - 6, 1)
    return float(np.sum(w * s * s) / dof)
