"""A dataset prior of depth: the mean GT depth per image cell over a set of depth maps.

The prior answers "how far is the scene at this place of the image, on average over other images?"
without looking at the image itself. It is the trivial mean-depth baseline of the evaluation and a
realism statistic of depth maps (where, on average, near and far things sit in the image).

Definitions (``depth`` is a float map in metres, 0 = no depth at that pixel):

- **cell**: the image is tiled into square cells of ``cell_px`` x ``cell_px`` pixels from the top-left
  corner; the last row / column of cells is cut by the image border when the size is not a multiple
  of ``cell_px``. :func:`cell_sums` gives, per cell, the sum and the number of the valid (> 0) depths.
- **cell mean**: sum / count of a cell over all the maps pooled (every depth point weighs one, so a map
  with more points weighs more). Sparse GT (nuScenes lidar, ~0.2 % of the pixels) leaves most single
  pixels without a point in any other image; a cell gathers the points of a neighbourhood, so the
  prior is defined where the pixels are and is not penalised for the sparsity.
- **fallback** (:func:`filled_cell_means`): a cell with no point takes the mean over the smallest
  coarser cell that has points: cells of ``2 * cell_px``, ``4 * cell_px``, ... (each coarse cell is a
  2 x 2 block of the finer level's cells, from the same top-left corner), up to one cell covering the
  whole image, which is the pooled mean depth of every point. With no point at all there is no prior
  (None).
- **prior map** (:func:`prior_map`): the full-resolution map in which each pixel holds its cell's
  (filled) mean.
- **leave one cluster out** (:class:`ClusterCellSums`, :func:`leave_one_cluster_out`): the prior of
  an image is built only from the maps of the OTHER clusters (a cluster = a group of correlated images:
  one scene, one stretch of a drive). It keeps cell sums per cluster, so the prior of a cluster is the
  total minus its own sums: one pass over the maps, memory per cluster of one cell grid.

With ``cell_px = 1``, dense maps and one map per cluster, the prior of an image is exactly the
per-pixel mean of the other images (the classical leave-one-out mean depth).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Iterable, Optional, Sequence

import numpy as np

#: the fallback doubles the cell side at every level
COARSEN_FACTOR = 2


@dataclass(frozen=True)
class CellSums:
    """Per cell of one grid: the sum of the valid depths (float64) and their number (int64), both ``(gh, gw)``."""

    sums: np.ndarray
    counts: np.ndarray

    def __add__(self, other: "CellSums") -> "CellSums":
        return CellSums(self.sums + other.sums, self.counts + other.counts)

    def __sub__(self, other: "CellSums") -> "CellSums":
        return CellSums(self.sums - other.sums, self.counts - other.counts)

    @property
    def points(self) -> int:
        """Depth points over all cells."""
        return int(self.counts.sum())


def grid_shape(shape: tuple[int, int], cell_px: int) -> tuple[int, int]:
    """``(rows, columns)`` of cells tiling an image of ``shape = (h, w)`` (border cells may be partial)."""
    if cell_px < 1:
        raise ValueError(f"cell_px must be >= 1, got {cell_px}")
    h, w = shape
    return -(-h // cell_px), -(-w // cell_px)


def empty_cell_sums(shape: tuple[int, int], cell_px: int) -> CellSums:
    """Zero sums and counts on the cell grid of an image of ``shape = (h, w)``."""
    grid = grid_shape(shape, cell_px)
    return CellSums(np.zeros(grid, dtype=np.float64), np.zeros(grid, dtype=np.int64))


def _block_sum(values: np.ndarray, block: int, grid: tuple[int, int]) -> np.ndarray:
    """Sums of ``block`` x ``block`` blocks of ``values``, zero-padded at the bottom / right to ``grid * block``."""
    gh, gw = grid
    padded = np.zeros((gh * block, gw * block), dtype=values.dtype)
    padded[:values.shape[0], :values.shape[1]] = values
    return padded.reshape(gh, block, gw, block).sum(axis=(1, 3))


def cell_sums(depth: np.ndarray, cell_px: int) -> CellSums:
    """Sum and count of the valid (> 0, finite) depths of ``depth`` in each ``cell_px`` cell."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"expected a (h, w) depth map, got shape {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0)
    grid = grid_shape(depth.shape, cell_px)
    return CellSums(_block_sum(np.where(valid, depth, 0.0), cell_px, grid),
                    _block_sum(valid.astype(np.int64), cell_px, grid))


def _coarser(cells: CellSums) -> CellSums:
    grid = grid_shape(cells.sums.shape, COARSEN_FACTOR)
    return CellSums(_block_sum(cells.sums, COARSEN_FACTOR, grid), _block_sum(cells.counts, COARSEN_FACTOR, grid))


def _to_fine(coarse: np.ndarray, factor: int, grid: tuple[int, int]) -> np.ndarray:
    return np.repeat(np.repeat(coarse, factor, axis=0), factor, axis=1)[:grid[0], :grid[1]]


def filled_cell_means(cells: CellSums) -> Optional[np.ndarray]:
    """Mean depth of each cell; a cell without points takes the mean of the smallest coarser cell with points
    (module docstring: 2x, 4x, ... up to the pooled mean of every point). None when there is no point at all."""
    if cells.points == 0:
        return None
    grid = cells.sums.shape
    means = np.full(grid, np.nan, dtype=np.float64)
    level, factor = cells, 1
    while True:
        has = _to_fine(level.counts, factor, grid) > 0
        todo = np.isnan(means) & has
        if todo.any():
            level_means = np.divide(level.sums, level.counts, out=np.zeros_like(level.sums),
                                    where=level.counts > 0)
            means[todo] = _to_fine(level_means, factor, grid)[todo]
        if not np.isnan(means).any():
            return means
        level, factor = _coarser(level), factor * COARSEN_FACTOR


def prior_map(cells: CellSums, cell_px: int, shape: tuple[int, int]) -> Optional[np.ndarray]:
    """The full-resolution ``shape = (h, w)`` prior: each pixel holds its cell's filled mean (None: no point)."""
    if cells.sums.shape != grid_shape(shape, cell_px):
        raise ValueError(f"cell grid {cells.sums.shape} does not tile {shape} with {cell_px}-px cells")
    means = filled_cell_means(cells)
    if means is None:
        return None
    return _to_fine(means, cell_px, shape)


class ClusterCellSums:
    """Cell sums of depth maps per cluster, for priors that leave one cluster out (one grid per cluster)."""

    def __init__(self, shape: tuple[int, int], cell_px: int) -> None:
        self.shape = tuple(shape)
        self.cell_px = int(cell_px)
        self.total = empty_cell_sums(self.shape, self.cell_px)
        self.by_cluster: dict[Hashable, CellSums] = {}

    def add(self, cluster: Hashable, depth: np.ndarray) -> None:
        """Add one depth map of ``cluster`` (``shape``, 0 = no depth)."""
        if np.shape(depth) != self.shape:
            raise ValueError(f"depth map {np.shape(depth)} is not {self.shape}")
        cells = cell_sums(depth, self.cell_px)
        self.by_cluster[cluster] = self.by_cluster.get(cluster, empty_cell_sums(self.shape, self.cell_px)) + cells
        self.total = self.total + cells

    @property
    def clusters(self) -> tuple[Hashable, ...]:
        return tuple(self.by_cluster)

    def others(self, cluster: Hashable) -> CellSums:
        """Cell sums of every cluster but ``cluster`` (all of them for a cluster never added)."""
        own = self.by_cluster.get(cluster)
        return self.total if own is None else self.total - own

    def leave_out(self, cluster: Hashable) -> Optional[np.ndarray]:
        """Prior map from the other clusters' depth (None when they hold no point)."""
        return prior_map(self.others(cluster), self.cell_px, self.shape)


def leave_one_cluster_out(depths: Sequence[np.ndarray], clusters: Sequence[Hashable],
                          cell_px: int) -> list[Optional[np.ndarray]]:
    """For each depth map, the prior map from the maps of the other clusters (None where they hold no point).

    ``depths`` share one shape; ``clusters[i]`` labels ``depths[i]``."""
    if len(depths) != len(clusters):
        raise ValueError(f"need one cluster label per depth map, got {len(clusters)} for {len(depths)}")
    if not depths:
        return []
    acc = ClusterCellSums(np.shape(depths[0]), cell_px)
    for cluster, depth in zip(clusters, depths):
        acc.add(cluster, depth)
    return [acc.leave_out(c) for c in clusters]


def pooled_prior(depths: Iterable[np.ndarray], cell_px: int) -> Optional[np.ndarray]:
    """Prior map from all ``depths`` together (no cluster left out; None for no point or no map)."""
    total: Optional[CellSums] = None
    shape = None
    for depth in depths:
        cells = cell_sums(depth, cell_px)
        total, shape = (cells if total is None else total + cells), np.shape(depth)
    return None if total is None else prior_map(total, cell_px, shape)
