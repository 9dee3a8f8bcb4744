"""Cubemap faces of an ERP camera: face frames, pinhole intrinsics, ray ↔ face pixel, resampling.

Six pinhole faces share the ERP camera centre.  Each face is an OpenCV pinhole camera
(x right, y down, z forward) of ``face_size`` × ``face_size`` pixels and a square field of view
``fov_deg`` ≥ 90° (faces overlap when > 90°).  ``R_cam_face`` maps face-frame vectors to the
ERP camera frame (x right, y down, z forward); its columns are the face's x, y, z axes:

=====  =========  ========  ========  ================================================
index  name       z (view)  x, y      picture
=====  =========  ========  ========  ================================================
0      front      +z        +x, +y    the centre of the ERP image
1      right      +x        −z, +y    yaw 90° to the right, y stays down
2      back       −z        −x, +y    yaw 180°
3      left       −x        +z, +y    yaw 90° to the left
4      up         −y        +x, +z    pitch up 90°: image right = camera right, image
                                      down = camera forward (the front face continues
                                      below the up face's bottom edge)
5      down       +y        +x, −z    pitch down 90°: image right = camera right, image
                                      top = camera forward
=====  =========  ========  ========  ================================================

All six are right-handed (x × y = z).  Face pixel coordinates are index coordinates (integer
= pixel centre) as in OpenCV: K = [[f, 0, c], [0, f, c], [0, 0, 1]] with c = (N − 1) / 2 and
f = (N / 2) / tan(fov / 2), so the face edges are at −0.5 and N − 0.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from ._backend import as_float, is_torch, ns
from .bilinear import bilinear_taps
from .erp import pixel_to_ray, ray_grid, ray_to_pixel
from .resample import ErpSampler, RemapMaps

FACE_NAMES = ("front", "right", "back", "left", "up", "down")
"""Face order of every (6, …) cubemap array; their view axes are +z, +x, −z, −x, −y, +y."""

NUM_FACES = len(FACE_NAMES)

MIN_FACE_FOV_DEG = 90.0
"""Smallest face field of view: six 90° faces tile the sphere exactly."""

MAX_FACE_FOV_DEG = 180.0
"""Exclusive upper bound: a pinhole cannot see 180°."""

EDGE_TOLERANCE_PX = 1e-9
"""Rays this close (pixels) outside a face's edge still count as inside (rounding at shared edges)."""

_R_CAM_FACE = np.array([
    [[1, 0, 0], [0, 1, 0], [0, 0, 1]],      # front: x=+x, y=+y, z=+z (columns)
    [[0, 0, 1], [0, 1, 0], [-1, 0, 0]],     # right: x=-z, y=+y, z=+x
    [[-1, 0, 0], [0, 1, 0], [0, 0, -1]],    # back:  x=-x, y=+y, z=-z
    [[0, 0, -1], [0, 1, 0], [1, 0, 0]],     # left:  x=+z, y=+y, z=-x
    [[1, 0, 0], [0, 0, -1], [0, 1, 0]],     # up:    x=+x, y=+z, z=-y
    [[1, 0, 0], [0, 0, 1], [0, -1, 0]],     # down:  x=+x, y=-z, z=+y
], dtype=np.float64)
_R_CAM_FACE.setflags(write=False)


@dataclass(frozen=True)
class CubemapConfig:
    """Cubemap layout.

    face_size: side N of every square face in pixels.
    fov_deg: field of view of each face (horizontal = vertical), degrees, in [90, 180).
        90 tiles the sphere exactly; more makes neighbouring faces overlap, so features near a
        face edge are also fully inside a neighbour (what feature tracking and flow want).
    """

    face_size: int = 256
    fov_deg: float = 90.0

    def __post_init__(self):
        if int(self.face_size) != self.face_size or self.face_size < 1:
            raise ValueError(f"CubemapConfig.face_size must be a positive integer, got {self.face_size}")
        if not MIN_FACE_FOV_DEG <= self.fov_deg < MAX_FACE_FOV_DEG:
            raise ValueError(f"CubemapConfig.fov_deg must be in [{MIN_FACE_FOV_DEG}, {MAX_FACE_FOV_DEG}), "
                             f"got {self.fov_deg}")

    @property
    def focal(self) -> float:
        """Focal length in pixels: (N / 2) / tan(fov / 2)."""
        return (self.face_size / 2) / math.tan(math.radians(self.fov_deg) / 2)

    @property
    def center(self) -> float:
        """Principal point coordinate (N − 1) / 2 (both axes)."""
        return (self.face_size - 1) / 2


def face_rotations() -> np.ndarray:
    """R_cam_face: (6, 3, 3) in ``FACE_NAMES`` order; columns = face x, y, z axes in the camera frame."""
    return _R_CAM_FACE.copy()


def face_intrinsics(cfg: CubemapConfig) -> np.ndarray:
    """Pinhole matrix K (3, 3) shared by all faces (OpenCV: integer pixel index = pixel centre)."""
    f, c = cfg.focal, cfg.center
    return np.array([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]])


def _rotations_like(ref):
    """R_cam_face as an array of ref's kind (torch tensor on ref's device and dtype, or numpy)."""
    if is_torch(ref):
        import torch

        return torch.tensor(_R_CAM_FACE.copy(), dtype=ref.dtype, device=ref.device)
    return _R_CAM_FACE


def face_pixel_to_ray(face, x, y, cfg: CubemapConfig):
    """Face pixel index coordinates → unit rays in the ERP camera frame.

    face: int or (*) integer face indices; x, y: (*) pixel index coordinates (broadcast with face).
    Returns rays_cam (*, 3).  numpy or torch.
    """
    xp = ns(x, y)
    x, y = as_float(x), as_float(y)
    f, c = cfg.focal, cfg.center
    a, b = (x - c) / f, (y - c) / f
    norm = xp.sqrt(a * a + b * b + 1.0)
    rays_face = xp.stack([a / norm, b / norm, 1.0 / norm], axis=-1)
    R = _rotations_like(rays_face)[face]
    return xp.matmul(R, rays_face[..., None])[..., 0]


def _most_aligned_face(rays_cam):
    """rays (*, 3) → index (*) of the face whose view axis has the largest dot product with the ray."""
    z_axes = _rotations_like(rays_cam)[:, :, 2]
    dots = rays_cam @ z_axes.T
    return dots.argmax(-1)


def ray_to_face_pixel(rays_cam, cfg: CubemapConfig, face=None):
    """Rays in the camera frame → face pixel index coordinates.

    rays_cam: (*, 3), any non-zero length.  face: ``None`` to pick for each ray the face whose
    view axis is most aligned with it (then the ray is always inside), else an int or (*)
    integer face indices to project into.
    Returns ``(face (*) int, x (*), y (*), inside (*) bool)``: inside = in front of the face and
    within its image ([−0.5, N − 0.5] on both axes, ± ``EDGE_TOLERANCE_PX``).  Rays behind the
    face give x = y = NaN.  numpy or torch.
    """
    xp = ns(rays_cam)
    rays_cam = as_float(rays_cam)
    if face is None:
        face = _most_aligned_face(rays_cam)
    R = _rotations_like(rays_cam)[face]
    rf = xp.matmul(xp.swap_last(R), rays_cam[..., None])[..., 0]
    a, b, z = xp.unbind(rf, axis=-1)
    front = z > 0
    z_safe = xp.where(front, z, float("nan"))
    f, c = cfg.focal, cfg.center
    x, y = f * a / z_safe + c, f * b / z_safe + c
    lo, hi = -0.5 - EDGE_TOLERANCE_PX, cfg.face_size - 0.5 + EDGE_TOLERANCE_PX
    inside = front & (x >= lo) & (x <= hi) & (y >= lo) & (y <= hi)
    return _broadcast_index(face, front), x, y, inside


def _broadcast_index(face, ref):
    """Face index (int or array) broadcast to ref's shape, as an int64 array of ref's kind."""
    if is_torch(ref):
        import torch

        return torch.as_tensor(face, device=ref.device).long().expand(ref.shape).clone()
    return np.broadcast_to(np.asarray(face, dtype=np.int64), ref.shape).copy()


def _face_grid(cfg: CubemapConfig):
    """(faces (6, 1, 1), x (1, 1, N), y (1, N, 1)) index grids of all face pixels."""
    n = cfg.face_size
    idx = np.arange(n, dtype=np.float64)
    return np.arange(NUM_FACES)[:, None, None], idx[None, None, :], idx[None, :, None]


def _face_rays(cfg: CubemapConfig) -> np.ndarray:
    """(6, N, N, 3) unit rays of every face pixel (``face_pixel_to_ray`` of all of them): the face-frame
    rays once, then one (N², 3) × (3, 3) product per face (its rotation permutes and flips their axes,
    so the numbers are exactly the same; half the time of the broadcast product)."""
    _, x, y = _face_grid(cfg)
    in_face = face_pixel_to_ray(0, x, y, cfg)[0]   # (N, N, 3): the front face's frame is the camera frame
    rays = np.empty((NUM_FACES,) + in_face.shape)
    for f in range(NUM_FACES):
        np.matmul(in_face, _R_CAM_FACE[f].T, out=rays[f])
    return rays


class CubemapProjector:
    """ERP image ↔ six cubemap faces with lookup maps computed once per configuration.

    cfg: the cubemap layout (``cfg.fov_deg`` is the FACE field of view).
    erp_height, erp_width: size of the ERP images; fov_deg: the ERP image's field of view
    ``[lon_min, lon_max, lat_min, lat_max]`` (None = full sphere).  fixed_point: resample with
    OpenCV's fixed-point maps (1/32 pixel positions, several times faster; see
    ``resample.RemapMaps``) or, if False, with the float32 maps.

    Attributes:
        K (3, 3): face intrinsics; R_cam_face (6, 3, 3): face rotations.
        face_rays (6, N, N, 3): unit ray of every face pixel in the ERP camera frame (float64).
        face_valid (6, N, N) bool: face pixels whose ray is inside the ERP field of view.
        erp_face (H, W) int: the face each ERP pixel is read from by ``faces_to_erp`` (built on
        first use, with the rest of what ``faces_to_erp`` needs).
    """

    def __init__(self, cfg: CubemapConfig, erp_height: int, erp_width: int, fov_deg=None,
                 fixed_point: bool = True):
        self.cfg = cfg
        self.erp_height, self.erp_width, self.fov_deg = int(erp_height), int(erp_width), fov_deg
        self.K = face_intrinsics(cfg)
        self.R_cam_face = face_rotations()
        self.face_rays = _face_rays(cfg)
        u, v = ray_to_pixel(self.face_rays, self.erp_width, self.erp_height, fov_deg)
        self._erp_sampler = ErpSampler(self.erp_height, self.erp_width, u, v, fov_deg, fixed_point)
        self.face_valid = self._erp_sampler.valid
        self._fixed_point = fixed_point

    @cached_property
    def _atlas(self) -> tuple[np.ndarray, RemapMaps, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """What ``faces_to_erp`` needs, built on first use (the tracker never does; a third of the
        set-up time): (erp_face, the maps into the face atlas, its ring fill ``_atlas_ring``).

        faces_to_erp samples an atlas of the six faces stacked vertically, (6·(N+2), N+2), each
        padded by a one-pixel ring interpolated from the neighbouring faces."""
        n = self.cfg.face_size
        face, x, y, _ = ray_to_face_pixel(ray_grid(self.erp_height, self.erp_width, self.fov_deg), self.cfg)
        return face, RemapMaps(x + 1, y + 1 + face * (n + 2), self._fixed_point), _atlas_ring(self.cfg)

    @property
    def erp_face(self) -> np.ndarray:
        """(H, W) int: the face each ERP pixel is read from by ``faces_to_erp``."""
        return self._atlas[0]

    def erp_to_faces(self, img: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """ERP image (H, W[, C]) → faces (6, N, N[, C]) of the same dtype (0 outside a partial fov).

        Bilinear by default; pass ``cv2.INTER_NEAREST`` for depth or label maps.
        """
        return self._erp_sampler(img, interpolation)

    def faces_to_erp(self, faces: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """Faces (6, N, N[, C]) → ERP image (H, W[, C]); each ERP pixel comes from its most-aligned face.

        ERP pixels within half a face pixel of a 90° face's edge blend the face with a border
        ring interpolated from its neighbours, so seams stay seamless; faces wider than 90°
        are read well inside their edges.
        """
        faces = np.asarray(faces)
        n = self.cfg.face_size
        if faces.shape[:3] != (NUM_FACES, n, n):
            raise ValueError(f"faces of shape {faces.shape} do not match ({NUM_FACES}, {n}, {n}[, C])")
        chan = faces.shape[3:]
        atlas = np.empty((NUM_FACES, n + 2, n + 2) + chan, faces.dtype)
        atlas[:, 1:-1, 1:-1] = faces
        _, maps, (ring_dst, ring_src, ring_w) = self._atlas
        taps = faces.reshape((-1,) + chan)[ring_src].astype(np.float32)      # (R, 4[, C])
        w = ring_w.reshape(ring_w.shape + (1,) * len(chan))
        atlas.reshape((-1,) + chan)[ring_dst] = _cast_like(np.sum(taps * w, axis=1), faces.dtype)
        atlas = atlas.reshape((NUM_FACES * (n + 2), n + 2) + chan)
        return maps(atlas, interpolation, cv2.BORDER_REPLICATE)

    def face_pixels_to_erp(self, face_idx, x, y):
        """Face pixel index coordinates (face (*) or int, x, y (*)) → ERP index coordinates (u, v) (*)."""
        rays = face_pixel_to_ray(face_idx, x, y, self.cfg)
        return ray_to_pixel(rays, self.erp_width, self.erp_height, self.fov_deg)

    def erp_pixels_to_face(self, u, v):
        """ERP index coordinates (*) → (face (*), x (*), y (*)) in the most-aligned face."""
        rays = pixel_to_ray(u, v, self.erp_width, self.erp_height, self.fov_deg)
        face, x, y, _ = ray_to_face_pixel(rays, self.cfg)
        return face, x, y


def _atlas_ring(cfg: CubemapConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bilinear fill of the one-pixel border ring of the padded face atlas (6, N+2, N+2).

    Each ring pixel's ray (the face's pinhole extended by one pixel) is looked up in its
    most-aligned face (a neighbour for 90° faces, the face itself for wider ones).
    Returns ``(dst (R,), src (R, 4), weights (R, 4) float32)``: flat indices into the padded
    atlas, flat indices into (6, N, N) and the bilinear weights of the four source pixels.
    """
    n = cfg.face_size
    p = np.arange(-1, n + 1)
    x, y = np.meshgrid(p, p)
    ring = (x < 0) | (x >= n) | (y < 0) | (y >= n)
    faces = np.repeat(np.arange(NUM_FACES), ring.sum())
    rx, ry = np.tile(x[ring], NUM_FACES), np.tile(y[ring], NUM_FACES)
    src_face, sx, sy, _ = ray_to_face_pixel(face_pixel_to_ray(faces, rx, ry, cfg), cfg)
    taps = bilinear_taps(sx, sy, n, n, outside="clamp")
    (y0, y1), (x0, x1) = taps.rows, taps.cols
    base = src_face * n * n
    src = np.stack([base + y0 * n + x0, base + y0 * n + x1, base + y1 * n + x0, base + y1 * n + x1], axis=-1)
    dst = (faces * (n + 2) + (ry + 1)) * (n + 2) + (rx + 1)
    return dst, src, taps.weights().T.astype(np.float32)


def _cast_like(values: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Float values → dtype, rounding and clipping for integer dtypes."""
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        values = np.clip(np.rint(values), info.min, info.max)
    return values.astype(dtype)
