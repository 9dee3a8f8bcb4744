"""Synthetic matched 3D points with ray-shaped covariances (shared by the vo tests)."""

from __future__ import annotations

import numpy as np

from omnivo.geometry.poses import exp_so3, make_pose, transform_points


def ray_covariances(points: np.ndarray, sigma_along: np.ndarray, sigma_across: np.ndarray) -> np.ndarray:
    """(N, 3) points seen from the origin → (N, 3, 3) covariances, σ_along on the ray."""
    r = points / np.linalg.norm(points, axis=-1, keepdims=True)
    rr = np.einsum("ni,nj->nij", r, r)
    return (sigma_along ** 2)[:, None, None] * rr + (sigma_across ** 2)[:, None, None] * (np.eye(3) - rr)


def random_motion(rng, max_angle=0.2, max_trans=0.5) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return make_pose(exp_so3(axis * rng.uniform(0, max_angle)), rng.uniform(-max_trans, max_trans, 3))


def matched_points(rng, T_dst_src, n=300, outlier_fraction=0.0):
    """Points around the camera, their covariances in both frames, noisy observations, outliers."""
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    p_true = dirs * rng.uniform(1.0, 8.0, (n, 1))
    q_true = transform_points(T_dst_src, p_true)

    def observe(x):
        r = np.linalg.norm(x, axis=-1)
        cov = ray_covariances(x, 0.01 * r ** 2, 0.002 * r)
        noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.normal(size=x.shape))
        return x + noise, cov

    p, cov_p = observe(p_true)
    q, cov_q = observe(q_true)
    n_out = int(round(outlier_fraction * n))
    out = rng.choice(n, n_out, replace=False)
    q[out] = rng.normal(size=(n_out, 3)) * 4.0
    is_outlier = np.zeros(n, bool)
    is_outlier[out] = True
    return p, q, cov_p, cov_q, is_outlier
