"""Resumable distributed sampling: a DistributedSampler that can start mid-epoch.

Together with datasets that draw their augmentation from ``(seed, epoch, index)`` (``set_epoch``,
as :class:`omnivo.synth.dataset.SynthStereoDataset` and the normal stage's dataset do), a resumed
run — with any worker count — sees exactly the same samples.
"""

from __future__ import annotations

from typing import Iterator

from torch.utils.data import DistributedSampler


class ResumableDistributedSampler(DistributedSampler):
    """``DistributedSampler`` (shuffled per epoch from ``seed``) with ``set_start(skip)``.

    The first ``skip`` indices of this rank's share of the epoch are left out; ``set_epoch`` resets
    the skip to 0.  Works for a single process too (``num_replicas=1, rank=0``).
    """

    def __init__(self, dataset, num_replicas: int, rank: int, seed: int, shuffle: bool = True):
        super().__init__(dataset, num_replicas=num_replicas, rank=rank, shuffle=shuffle, seed=seed, drop_last=True)
        self.skip = 0

    def set_epoch(self, epoch: int) -> None:
        super().set_epoch(epoch)
        self.skip = 0

    def set_start(self, skip: int) -> None:
        self.skip = skip

    def __len__(self) -> int:
        return self.num_samples - self.skip

    def __iter__(self) -> Iterator[int]:
        for i, index in enumerate(super().__iter__()):
            if i >= self.skip:
                yield index
