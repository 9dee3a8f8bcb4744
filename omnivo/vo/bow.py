"""Bag of binary words over ORB features on the cubemap faces: the alternative place descriptor to
:mod:`omnivo.vo.place_recognition`'s Fourier magnitudes (issue 18, section 1; compared in
``tools/place_recognition_figures.py``).

- **Features**: the grey ERP image is projected to the six cubemap faces
  (:class:`~omnivo.geometry.cubemap.CubemapProjector`, faces slightly wider than 90° so that ORB's
  border, where it detects nothing, falls in a neighbour's core); ORB (``cv2.ORB_create``) on each
  face, at most ``features_per_face``.
- **Vocabulary** (:class:`Vocabulary`): a flat set of binary words, trained by k-majority (k-means on
  the Hamming distance, each word the bitwise majority of its descriptors; :func:`train_vocabulary`,
  deterministic for a seed) on renders that are not the evaluation sequences
  (``tools/train_bow_vocabulary.py`` writes the committed ``bow_vocabulary.npz``), with the idf
  weights log(N / nᵢ) of the training images.
- **Descriptor** (:class:`BowDescriptor`): the tf-idf histogram of the image's words, L1-normalised,
  stored sparsely; the similarity of two is 1 − ½‖a − b‖₁ = Σ min(aᵢ, bᵢ) (DBoW2's L1 score), in
  [0, 1].

Heading: a yaw by a multiple of 90° permutes the side faces and turns the up and down faces in
their plane (both exact on the pixel grid when the ERP width is a multiple of 4); ORB's orientation
makes the latter nearly invariant.  Other yaws move features across faces and change their
perspective: not invariant (measured in the tool: similarity ≈ 0.5 to itself).  Unlike the Fourier
descriptor, the histogram gives no yaw; :func:`heading_aligned_similarity` borrows the Fourier one's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from omnivo.errors import InputError
from omnivo.geometry.cubemap import CubemapConfig, CubemapProjector

from .place_recognition import PlaceDescriptor, longitude_shift

DESCRIPTOR_BYTES = 32
"""ORB descriptors are 256 bits."""
DESCRIPTOR_BITS = 8 * DESCRIPTOR_BYTES
VOCABULARY_FILE = Path(__file__).with_name("bow_vocabulary.npz")
"""The committed vocabulary (``tools/train_bow_vocabulary.py``)."""
MAJORITY = 0.5
"""A word's bit is set when more than this share of its descriptors have it set (ties: 0)."""


@dataclass(frozen=True)
class BowConfig:
    """Settings of :class:`BowDescriber`."""

    face_size: int = 128
    """Side of each cubemap face in pixels (a 512-wide ERP has 128 pixels per 90°)."""
    face_fov_deg: float = 110.0
    """Field of view of each face: its 90° core is ``face_size`` · tan 45° / tan 55° ≈ 0.7 of it,
    so the border ORB leaves out (``edge_px``) lies in the neighbours' cores."""
    features_per_face: int = 150
    """ORB's ``nfeatures`` on each face."""
    levels: int = 4
    """ORB's pyramid levels (scale 1.2 each): more find nothing on a face this small."""
    edge_px: int = 19
    """ORB's ``edgeThreshold`` (and ``patchSize`` is 31, ORB's own): about the face's margin outside its
    90° core."""
    fast_threshold: int = 10
    """ORB's FAST threshold (grey levels); the renders' low-contrast walls need less than OpenCV's 20."""


@dataclass(frozen=True, eq=False)
class Vocabulary:
    """words: (K, 32) uint8 binary words; idf: (K,) float32 inverse document frequencies."""

    words: np.ndarray
    idf: np.ndarray

    def __len__(self) -> int:
        return len(self.words)

    def quantise(self, descriptors: np.ndarray) -> np.ndarray:
        """ORB descriptors (M, 32) uint8 → (M,) int word index of the nearest word (Hamming)."""
        if len(descriptors) == 0:
            return np.zeros(0, np.int64)
        matches = cv2.BFMatcher(cv2.NORM_HAMMING).match(np.ascontiguousarray(descriptors), self.words)
        out = np.empty(len(descriptors), np.int64)
        for m in matches:
            out[m.queryIdx] = m.trainIdx
        return out

    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, words=self.words, idf=self.idf)

    @classmethod
    def load(cls, path: str | Path = VOCABULARY_FILE) -> "Vocabulary":
        """Read a vocabulary written by :meth:`save`; InputError naming the file when it is not one."""
        try:
            with np.load(path) as data:
                words, idf = data["words"], data["idf"]
        except (OSError, KeyError, ValueError) as e:
            raise InputError(f"{path}: not a bag-of-words vocabulary ({e})") from e
        if (words.ndim != 2 or words.shape[1] != DESCRIPTOR_BYTES or words.dtype != np.uint8
                or idf.shape != words.shape[:1]):
            raise InputError(f"{path}: vocabulary arrays of shapes {words.shape}, {idf.shape}; "
                             f"expected (K, {DESCRIPTOR_BYTES}) uint8 and (K,)")
        return cls(words, idf.astype(np.float32))


def _majority(bits: np.ndarray, labels: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Unpacked bits (M, 256) and labels (M,) → (bitwise majority words (k, 32) uint8, counts (k,))."""
    order = np.argsort(labels, kind="stable")
    counts = np.bincount(labels, minlength=k)
    present = np.flatnonzero(counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[present]
    sums = np.add.reduceat(bits[order].astype(np.int32), starts, axis=0)
    words = np.zeros((k, DESCRIPTOR_BITS), np.uint8)
    words[present] = sums > MAJORITY * counts[present, None]
    return np.packbits(words, axis=1), counts


def train_vocabulary(image_descriptors: list[np.ndarray], k: int, iterations: int = 10, seed: int = 0) -> Vocabulary:
    """k-majority clustering of ORB descriptors → :class:`Vocabulary` (deterministic for a seed).

    image_descriptors: per training image (Mᵢ, 32) uint8.  The words start as k distinct-index
    descriptors drawn with ``seed``; each iteration assigns every descriptor to its nearest word and
    sets each word to its members' bitwise majority; a word left empty takes the descriptor farthest
    from its word.  idf = log(N / nᵢ) over the N images (a word in no image gets log N)."""
    desc = np.concatenate(image_descriptors)
    if len(desc) < k:
        raise InputError(f"train_vocabulary: {len(desc)} descriptors for {k} words")
    bits = np.unpackbits(desc, axis=1)
    rng = np.random.default_rng(seed)
    vocab = Vocabulary(desc[np.sort(rng.choice(len(desc), k, replace=False))].copy(), np.ones(k, np.float32))
    for _ in range(iterations):
        labels = vocab.quantise(desc)
        words, counts = _majority(bits, labels, k)
        empty = np.flatnonzero(counts == 0)
        if len(empty):
            dist = np.count_nonzero(bits != np.unpackbits(vocab.words[labels], axis=1), axis=1)
            words[empty] = desc[np.argsort(-dist, kind="stable")[:len(empty)]]
        vocab = Vocabulary(words, vocab.idf)
    n_images = len(image_descriptors)
    df = np.zeros(k, np.int64)
    for d in image_descriptors:
        df[np.unique(vocab.quantise(d))] += 1
    idf = np.log(n_images / np.maximum(df, 1)).astype(np.float32)
    idf[df == 0] = np.log(n_images)
    return Vocabulary(vocab.words, idf)


@dataclass(frozen=True, eq=False)
class BowDescriptor:
    """words: (n,) uint16 distinct word indices; weights: (n,) float32 tf-idf, summing to 1."""

    words: np.ndarray
    weights: np.ndarray

    @property
    def nbytes(self) -> int:
        return self.words.nbytes + self.weights.nbytes

    def dense(self, k: int) -> np.ndarray:
        """(k,) float32 histogram."""
        out = np.zeros(k, np.float32)
        out[self.words] = self.weights
        return out


def histogram(words: np.ndarray, vocab: Vocabulary) -> BowDescriptor:
    """Word indices (M,) of one image → its L1-normalised tf-idf :class:`BowDescriptor`."""
    ids, counts = np.unique(words, return_counts=True)
    weights = counts.astype(np.float32) / max(len(words), 1) * vocab.idf[ids]
    total = float(weights.sum())
    return BowDescriptor(ids.astype(np.uint16), (weights / total if total > 0 else weights).astype(np.float32))


def similarity(a: BowDescriptor, b: BowDescriptor) -> float:
    """1 − ½‖a − b‖₁ = Σ min(aᵢ, bᵢ) of two L1-normalised histograms, in [0, 1] (1 = the same words)."""
    common, ia, ib = np.intersect1d(a.words, b.words, assume_unique=True, return_indices=True)
    return float(np.minimum(a.weights[ia], b.weights[ib]).sum()) if len(common) else 0.0


class BowDescriber:
    """grey ERP image (H, W) uint8 → :class:`BowDescriptor`; the cubemap maps are made once per image size."""

    def __init__(self, vocab: Vocabulary | None = None, cfg: BowConfig = BowConfig()):
        self.vocab = vocab if vocab is not None else Vocabulary.load()
        self.cfg = cfg
        self._projectors: dict[tuple[int, int], CubemapProjector] = {}
        self._orb = cv2.ORB_create(nfeatures=cfg.features_per_face, nlevels=cfg.levels, edgeThreshold=cfg.edge_px,
                                   fastThreshold=cfg.fast_threshold)

    def faces(self, grey: np.ndarray) -> np.ndarray:
        """(6, N, N) uint8 cubemap faces of a grey ERP image."""
        key = grey.shape[:2]
        if key not in self._projectors:
            self._projectors[key] = CubemapProjector(CubemapConfig(self.cfg.face_size, self.cfg.face_fov_deg), *key)
        return self._projectors[key].erp_to_faces(grey)

    def features(self, grey: np.ndarray) -> np.ndarray:
        """(M, 32) uint8 ORB descriptors of all six faces."""
        out = [d for face in self.faces(grey) if (d := self._orb.detectAndCompute(face, None)[1]) is not None]
        return np.concatenate(out) if out else np.zeros((0, DESCRIPTOR_BYTES), np.uint8)

    def __call__(self, grey: np.ndarray) -> BowDescriptor:
        return histogram(self.vocab.quantise(self.features(grey)), self.vocab)


@dataclass
class BowDatabase:
    """Descriptors of keyframes, searchable like ``place_recognition.KeyframeDatabase``; memory is
    bounded by ``capacity`` (the oldest go first).  A query scores every stored keyframe at once
    over the concatenated sparse histograms (one pass over their entries)."""

    capacity: int = 100_000
    indices: list[int] = field(default_factory=list)
    descriptors: list[BowDescriptor] = field(default_factory=list)
    _flat: tuple | None = None

    def add(self, index: int, descriptor: BowDescriptor) -> None:
        self.indices.append(int(index))
        self.descriptors.append(descriptor)
        if len(self.indices) > self.capacity:
            del self.indices[0], self.descriptors[0]
        self._flat = None

    def __len__(self) -> int:
        return len(self.indices)

    def nbytes(self) -> int:
        """Bytes held by the sparse histograms."""
        return sum(d.nbytes for d in self.descriptors)

    def _concatenated(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._flat is None:
            owner = np.repeat(np.arange(len(self.descriptors)), [len(d.words) for d in self.descriptors])
            self._flat = (np.concatenate([d.words for d in self.descriptors]),
                          np.concatenate([d.weights for d in self.descriptors]), owner)
        return self._flat

    def query(self, descriptor: BowDescriptor, before: int, skip_recent: int = 0, top: int = 5) -> list:
        """The ``top`` most similar keyframes older than ``before − skip_recent``, as (index, similarity)."""
        if not self.descriptors:
            return []
        words, weights, owner = self._concatenated()
        q = np.zeros(max(int(words.max()), int(descriptor.words.max(initial=0))) + 1, np.float32)
        q[descriptor.words] = descriptor.weights
        scores = np.bincount(owner, np.minimum(q[words], weights), minlength=len(self.descriptors))
        keep = np.flatnonzero(np.asarray(self.indices) < before - skip_recent)
        order = keep[np.argsort(-scores[keep], kind="stable")[:top]]
        return [(self.indices[j], float(scores[j])) for j in order]


def heading_aligned_similarity(describer: BowDescriber, grey_query: np.ndarray, query_fourier: PlaceDescriptor,
                               candidate_fourier: PlaceDescriptor, candidate: BowDescriptor) -> float:
    """BoW similarity of a query to a candidate after turning the query (H, W) to the candidate's heading
    by the Fourier descriptors' yaw (``place_recognition.longitude_shift``, rounded to whole columns):
    the histogram's lack of invariance to arbitrary yaws is removed, at one BoW description per candidate."""
    shift = longitude_shift(candidate_fourier, query_fourier)
    columns = int(round(-shift / (2 * np.pi) * grey_query.shape[1]))
    return similarity(describer(np.roll(grey_query, columns, axis=1)), candidate)
