"""Frame-to-frame matching on cubemap faces: grid keypoints, dense flow, forward-backward check.

Both frames' bottom images are projected to six overlapping pinhole faces
(:class:`~omnivo.geometry.cubemap.CubemapProjector`, face FOV > 90°).  Keypoints are picked on
every face, one per grid cell by Shi-Tomasi corner score, but only inside the face's own 90° core
(the directions for which that face is the most aligned), so every direction of the sphere is
sampled once.  Dense flow is computed on each face in both directions and refined by Lucas-Kanade
at the keypoints only (``refine_window``; cheap, and several times more precise than a coarse DIS
preset; the dense flow itself may run on downscaled faces, ``flow_scale``).  A keypoint is matched when its end point stays on the (overlapping) face and the
backward flow brings it back within ``fb_threshold_px``.  A keypoint that fails on its own face
is tracked again from its position on the neighbouring face it is closest to (re-projection; with
the overlap it lies well inside that face).  End points that leave that face too are *counted*
(``dropped_border``), never silently lost.
Matches are returned as unit rays in each frame's camera frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from omnivo.geometry.bilinear import bilinear_taps
from omnivo.geometry.cubemap import (NUM_FACES, CubemapConfig, CubemapProjector, face_pixel_to_ray,
                                     ray_to_face_pixel)
from .config import MatchingConfig
from .flow import OpticalFlow

CORE_HALF_ANGLE_DEG = 45.0
"""Half angle of a face's own region (six 90° faces tile the sphere)."""
LK_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.01)
"""Lucas-Kanade refinement: at most 20 iterations or a step below 0.01 px."""
GREY_SCALE = 1.0 / 255.0
"""uint8 grey → [0, 1] before the corner score, so ``min_corner_score`` is image-independent."""
SOBEL_APERTURE = 3
"""``cv2.cornerMinEigenVal``'s default Sobel aperture (its derivatives reach this many pixels across)."""


def auto_face_size(erp_width: int, face_fov_deg: float) -> int:
    """Face side whose centre pixel spans the ERP's angular pixel size (2π / W)."""
    focal = erp_width / (2.0 * math.pi)
    return int(round(2.0 * focal * math.tan(math.radians(face_fov_deg) / 2.0)))


def _flow_halvings(size: int, max_size: int, max_halvings: int) -> int:
    """How many times a flow face of ``size`` pixels is halved to fit ``max_size`` (0 = no limit),
    at most ``max_halvings``."""
    k = 0
    while max_size and k < max_halvings and size / 2 ** k > max_size:
        k += 1
    return k


@dataclass
class FaceView:
    """One frame on the cubemap: grey faces and keypoints.

    faces: (6, N, N) uint8 grey; kp_face: (K,) int face index; kp_xy: (K, 2) float face pixel
    index coordinates; kp_rays: (K, 3) unit rays in the camera frame; flow_faces: the faces at
    the dense flow's resolution (``flow_scale``; the same array when 1).
    """

    faces: np.ndarray
    kp_face: np.ndarray
    kp_xy: np.ndarray
    kp_rays: np.ndarray
    flow_faces: np.ndarray

    @property
    def num_keypoints(self) -> int:
        return len(self.kp_face)


@dataclass
class Matches:
    """Matches from a reference view's keypoints to a target view.

    index: (M,) keypoint indices into the reference view; face: (M,) face of the keypoint;
    xy_ref, xy_tgt: (M, 2) face pixel coordinates in the reference and target faces (same face);
    rays_ref, rays_tgt: (M, 3) unit rays in each frame's camera frame.
    Counts: keypoints (of the reference), dropped_border (end point left the face or the image's
    field of view, also on the neighbouring face), fb_rejected (failed the forward-backward check),
    reprojected (matched on the neighbouring face after failing on the keypoint's own face; for
    those, ``face`` and ``xy_ref`` are on the neighbouring face).
    """

    index: np.ndarray
    face: np.ndarray
    xy_ref: np.ndarray
    xy_tgt: np.ndarray
    rays_ref: np.ndarray
    rays_tgt: np.ndarray
    keypoints: int
    dropped_border: int
    fb_rejected: int
    reprojected: int = 0
    """Matches found on the neighbouring face after failing on the keypoint's own face."""

    def __len__(self) -> int:
        return len(self.index)

    def subset(self, keep: np.ndarray) -> "Matches":
        """The matches selected by a boolean mask (counts unchanged)."""
        return Matches(self.index[keep], self.face[keep], self.xy_ref[keep], self.xy_tgt[keep],
                       self.rays_ref[keep], self.rays_tgt[keep], self.keypoints, self.dropped_border,
                       self.fb_rejected, self.reprojected)


class CubemapMatcher:
    """Keypoints and flow matches on the cubemap of an ERP camera of fixed size.

    cfg: matching settings; erp_height, erp_width, fov_deg: the ERP images; flow: an
    :class:`~omnivo.vo.flow.OpticalFlow` backend; valid: optional (H, W) bool mask of the bottom
    camera (False: the rig's own body): no keypoint is taken there and no match may end there.
    Lookup maps are built once here.
    """

    def __init__(self, cfg: MatchingConfig, erp_height: int, erp_width: int, fov_deg, flow: OpticalFlow,
                 valid: np.ndarray | None = None):
        self.cfg = cfg
        self.flow = flow
        size = cfg.face_size or auto_face_size(erp_width, cfg.face_fov_deg)
        self.cube = CubemapConfig(face_size=size, fov_deg=cfg.face_fov_deg)
        self.projector = CubemapProjector(self.cube, erp_height, erp_width, fov_deg)
        self._face_ok = self.projector.face_valid
        if valid is not None:
            masked = self.projector.erp_to_faces(np.asarray(valid, dtype=np.uint8), cv2.INTER_NEAREST) > 0
            self._face_ok = self._face_ok & masked
        self._core = self._core_slice()
        # the grid covers the core; each face pixel of the core belongs to one cell
        core_px = self._core.stop - self._core.start
        self._cell = core_px // cfg.grid_cells
        self._grid_px = self._cell * cfg.grid_cells
        self._valid_core = self._face_ok[:, self._core, self._core][:, :self._grid_px, :self._grid_px]
        self._score_slice = self._score_window()
        self._scaled_size = max(1, int(round(size * cfg.flow_scale)))
        levels = _flow_halvings(self._scaled_size, cfg.flow_max_size, getattr(flow, "coarser_levels", 0))
        if levels:
            self.flow = flow.coarser(levels)
        self._flow_size = self._scaled_size
        for _ in range(levels):
            self._flow_size = max(1, (self._flow_size + 1) // 2)

    @property
    def face_size(self) -> int:
        return self.cube.face_size

    def _core_slice(self) -> slice:
        """Face pixel range [lo, hi) of the 90° core on both axes."""
        half = self.cube.focal * math.tan(math.radians(CORE_HALF_ANGLE_DEG))
        lo = int(math.ceil(self.cube.center - half))
        hi = int(math.floor(self.cube.center + half)) + 1
        return slice(max(lo, 0), min(hi, self.cube.face_size))

    def _score_window(self) -> slice:
        """Face pixel range of the corner scores: the keypoint grid and the pixels the structure tensor
        reads around it (its block and the Sobel aperture), so that the scores of the grid are those of
        the whole face."""
        reach = self.cfg.corner_block_size // 2 + SOBEL_APERTURE // 2 + 1
        lo = self._core.start
        return slice(max(lo - reach, 0), min(lo + self._grid_px + reach, self.face_size))

    def grey_faces(self, rgb: np.ndarray) -> np.ndarray:
        """ERP RGB (H, W, 3) uint8 → grey faces (6, N, N) uint8, smoothed by ``blur_sigma_px``."""
        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        if self.cfg.blur_sigma_px > 0:
            grey = cv2.GaussianBlur(grey, (0, 0), self.cfg.blur_sigma_px)
        return self.projector.erp_to_faces(grey)

    def view(self, rgb: np.ndarray) -> FaceView:
        """Project a bottom image and pick its grid keypoints."""
        faces = self.grey_faces(rgb)
        face, xy = self.keypoints(faces)
        rays = face_pixel_to_ray(face, xy[:, 0], xy[:, 1], self.cube)
        return FaceView(faces, face, xy, rays, self._flow_resolution(faces))

    def _flow_resolution(self, faces: np.ndarray) -> np.ndarray:
        """The faces at the dense flow's size: scaled to ``flow_scale``, then halved (``flow_max_size``).

        A reduction by at most two (the default 0.5, each halving) is a bilinear interpolation, which
        averages 2 × 2 pixels like a pyramid level; a larger one averages the pixels (``INTER_AREA``).
        ``INTER_AREA`` has no fast path for a ratio that is not an integer (233 → 116: 0.14 against
        0.01 ms a face, 466 → 116: 1.3 ms)."""
        if self._flow_size == self.face_size:
            return faces
        out = np.empty((NUM_FACES, self._flow_size, self._flow_size), faces.dtype)
        first = cv2.INTER_LINEAR if 2 * self._scaled_size + 1 >= self.face_size else cv2.INTER_AREA  # ≤ 2, rounded
        for i, f in enumerate(faces):
            if self._scaled_size != self.face_size:
                f = cv2.resize(f, (self._scaled_size, self._scaled_size), interpolation=first)
            while f.shape[0] != self._flow_size:
                half = max(1, (f.shape[0] + 1) // 2)
                f = cv2.resize(f, (half, half), interpolation=cv2.INTER_LINEAR)
            out[i] = f
        return out

    def _sample_flow(self, flow: np.ndarray, face: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Flow in face pixels at face coordinates, from a dense flow at the flow resolution."""
        s = self._flow_size / self.face_size
        at = xy if s == 1.0 else (xy + 0.5) * s - 0.5
        n = flow.shape[1]
        taps = bilinear_taps(at[:, 0], at[:, 1], n, n, outside="clamp")   # a point off the face reads its border
        values = taps.interpolate(flow, face, form="weights")
        return values if s == 1.0 else values / s

    def keypoints(self, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Best Shi-Tomasi corner per grid cell of each face's core.

        faces: (6, N, N) uint8.  Returns (face (K,) int, xy (K, 2) float face pixel coordinates).
        """
        g, c, lo = self.cfg.grid_cells, self._cell, self._core.start
        win = self._score_slice
        grey = faces[:, win, win].astype(np.float32) * np.float32(GREY_SCALE)
        scores = np.stack([cv2.cornerMinEigenVal(f, self.cfg.corner_block_size) for f in grey])
        k = lo - win.start
        core = scores[:, k:k + self._grid_px, k:k + self._grid_px]
        core = np.where(self._valid_core, core, -np.inf)
        cells = core.reshape(NUM_FACES, g, c, g, c).transpose(0, 1, 3, 2, 4).reshape(NUM_FACES, g, g, c * c)
        best = cells.argmax(-1)
        best_score = np.take_along_axis(cells, best[..., None], -1)[..., 0]
        face, gy, gx = np.nonzero(best_score > self.cfg.min_corner_score)
        b = best[face, gy, gx]
        x = lo + gx * c + b % c
        y = lo + gy * c + b // c
        return face.astype(np.int64), np.stack([x, y], axis=-1).astype(np.float64)

    def _refine(self, faces_0, faces_1, face, xy0, xy1):
        """Lucas-Kanade refinement of end points ``xy1`` (M, 2) of ``xy0`` on each face (M,)."""
        if self.cfg.refine_window <= 0:
            return xy1, np.ones(len(xy1), bool)
        win = (self.cfg.refine_window, self.cfg.refine_window)
        order = np.argsort(face, kind="stable")       # the points face by face, in their order
        bounds = np.searchsorted(face[order], np.arange(NUM_FACES + 1))
        p0 = xy0[order].astype(np.float32).reshape(-1, 1, 2)
        p1 = xy1[order].astype(np.float32).reshape(-1, 1, 2)
        ok_sorted = np.zeros(len(xy1), bool)
        for f in range(NUM_FACES):
            a, b = bounds[f], bounds[f + 1]
            if a == b:
                continue
            p1[a:b], status, _ = cv2.calcOpticalFlowPyrLK(
                faces_0[f], faces_1[f], p0[a:b], p1[a:b], winSize=win, maxLevel=self.cfg.refine_levels,
                criteria=LK_CRITERIA, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
            ok_sorted[a:b] = status.ravel() == 1
        out, ok = np.empty_like(xy1), np.empty(len(xy1), bool)
        out[order], ok[order] = p1.reshape(-1, 2), ok_sorted
        return out, ok

    def _on_face(self, face: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """(M,) bool: face pixel coordinates inside the face, the image's field of view and the mask."""
        n = self.face_size
        inside = (xy >= 0).all(-1) & (xy <= n - 1).all(-1)
        r = np.rint(xy[inside]).astype(np.int64)
        inside[inside] &= self._face_ok[face[inside], r[:, 1], r[:, 0]]
        return inside

    def _track(self, ref: FaceView, tgt: FaceView, fwd, bwd, face, xy):
        """Flow + refinement from face points (M,) of ``ref``; returns (end points, on_face, fb_ok).

        The backward check runs only from the end points that can still match (refined and on the
        face): the others are tried again or dropped whatever it says (fb_ok False for them)."""
        xy1 = xy + self._sample_flow(fwd, face, xy)
        xy1, ok1 = self._refine(ref.faces, tgt.faces, face, xy, xy1)
        on_face = self._on_face(face, xy1)
        live = np.nonzero(ok1 & on_face)[0]
        f, start = face[live], xy1[live]
        back = start + self._sample_flow(bwd, f, start)
        ok2 = np.ones(len(back), bool)
        if self.cfg.refine_backward:
            back, ok2 = self._refine(tgt.faces, ref.faces, f, start, back)
        fb_ok = np.zeros(len(xy), bool)
        fb_ok[live] = ok2 & (np.linalg.norm(back - xy[live], axis=-1) < self.cfg.fb_threshold_px)
        return xy1, on_face, fb_ok

    def _neighbour(self, rays: np.ndarray):
        """The second most aligned face of rays (M, 3) and their pixel coordinates there."""
        dots = rays @ self.projector.R_cam_face[:, :, 2].T
        second = np.argsort(-dots, axis=1)[:, 1]
        face, x, y, inside = ray_to_face_pixel(rays, self.cube, face=second)
        xy = np.stack([x, y], axis=-1)
        inside &= self._on_face(face, np.nan_to_num(xy, nan=-1.0))
        return face, xy, inside

    def match(self, ref: FaceView, tgt: FaceView) -> Matches:
        """Match the keypoints of ``ref`` into ``tgt`` with forward-backward checked flow.

        A keypoint whose match fails on its own face (end point off the face, or the check fails
        near the border) is tracked again from its position on the neighbouring face it is closest
        to, where it lies well inside (``reprojected``).
        """
        n = self._flow_size
        k = ref.num_keypoints
        if k == 0:
            empty = np.zeros((0,), np.int64)
            return Matches(empty, empty, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3)),
                           np.zeros((0, 3)), 0, 0, 0)
        faces = np.unique(ref.kp_face)
        if len(faces) == NUM_FACES:  # the usual case: no copies
            fwd, bwd = self.flow(ref.flow_faces, tgt.flow_faces), self.flow(tgt.flow_faces, ref.flow_faces)
        else:
            fwd = np.zeros((NUM_FACES, n, n, 2), np.float32)
            bwd = np.zeros((NUM_FACES, n, n, 2), np.float32)
            fwd[faces] = self.flow(ref.flow_faces[faces], tgt.flow_faces[faces])
            bwd[faces] = self.flow(tgt.flow_faces[faces], ref.flow_faces[faces])
        face, xy0 = ref.kp_face.copy(), ref.kp_xy.copy()
        xy1, on_face, fb_ok = self._track(ref, tgt, fwd, bwd, face, xy0)
        retry = np.nonzero(~(on_face & fb_ok))[0]
        f2, xy2, inside = self._neighbour(ref.kp_rays[retry])
        inside &= np.isin(f2, faces)
        retry, f2, xy2 = retry[inside], f2[inside], xy2[inside]
        r_xy1, r_on, r_fb = self._track(ref, tgt, fwd, bwd, f2, xy2)
        reproj = r_on & r_fb
        # keypoints re-tracked on a neighbour face take that attempt's outcome
        face[retry], xy0[retry], xy1[retry] = f2, xy2, r_xy1
        on_face[retry], fb_ok[retry] = r_on, r_fb
        keep = on_face & fb_ok
        idx = np.nonzero(keep)[0]
        rays_tgt = face_pixel_to_ray(face[idx], xy1[idx, 0], xy1[idx, 1], self.cube)
        return Matches(idx, face[idx], xy0[idx], xy1[idx], ref.kp_rays[idx], rays_tgt,
                       keypoints=k, dropped_border=int((~on_face).sum()),
                       fb_rejected=int((on_face & ~fb_ok).sum()), reprojected=int(reproj.sum()))
