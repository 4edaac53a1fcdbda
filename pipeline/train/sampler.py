"""Deterministic, resumable minibatches with condition-balanced hard views (paper §4.2).

Epoch ``e`` is a permutation of the samples drawn from ``(seed, e)`` (several concatenated when
``steps_per_epoch`` asks for more batches than one pass holds; ``drop_last``). Each global batch gets
its hard views from :func:`pipeline.data.pairs.balanced_views` with ``(view_seed, e, b)``, so the
conditions are uniformly distributed within a minibatch. Under DistributedDataParallel rank ``r`` of
``R`` takes every R-th item of the global batch, so the global batch is the same for any R.
"""

from __future__ import annotations

from typing import Iterator, Mapping

import numpy as np

from pipeline.data.pairs import balanced_views


def batches_per_epoch(n_samples: int, batch_size: int, steps_per_epoch: int | None) -> int:
    if steps_per_epoch is not None:
        return steps_per_epoch
    return n_samples // batch_size


def epoch_batches(
    n_samples: int,
    batch_size: int,
    epoch: int,
    seed: int,
    view_seed: int,
    probabilities: Mapping[str, float],
    steps_per_epoch: int | None = None,
) -> list[list[tuple[int, str, int]]]:
    """All global batches of ``epoch`` as lists of dataset keys ``(row, view, epoch)``."""
    n_batches = batches_per_epoch(n_samples, batch_size, steps_per_epoch)
    rng = np.random.default_rng([seed, epoch])
    need = n_batches * batch_size
    order: list[int] = []
    while len(order) < need:
        order += rng.permutation(n_samples).tolist()
    out = []
    for b in range(n_batches):
        rows = order[b * batch_size:(b + 1) * batch_size]
        views = balanced_views(batch_size, probabilities, np.random.default_rng([view_seed, epoch, b]))
        out.append([(int(r), v, epoch) for r, v in zip(rows, views)])
    return out


class BatchPlan:
    """A ``batch_sampler`` for one epoch: the global batches from ``start``, this rank's share of each."""

    def __init__(self, batches: list[list[tuple[int, str, int]]], start: int = 0, rank: int = 0, world: int = 1):
        self.batches = batches[start:]
        self.rank, self.world = rank, world

    def __len__(self) -> int:
        return len(self.batches)

    def __iter__(self) -> Iterator[list[tuple[int, str, int]]]:
        for batch in self.batches:
            yield batch[self.rank::self.world]
