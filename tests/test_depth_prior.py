"""The cell-mean depth prior (pipeline/data/depth_prior.py): cell sums, the coarser-cell fallback and
leave-one-cluster-out, on tiny hand-computed arrays."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.data.depth_prior import (
    ClusterCellSums,
    cell_sums,
    filled_cell_means,
    grid_shape,
    leave_one_cluster_out,
    pooled_prior,
    prior_map,
)


def test_cell_sums_count_only_valid_points_and_cut_the_border_cells():
    depth = np.array([[1.0, 2.0, 0.0, 4.0, 5.0],
                      [3.0, 0.0, 0.0, np.nan, 0.0],
                      [0.0, 6.0, 7.0, 0.0, -1.0]])
    cells = cell_sums(depth, 2)
    assert grid_shape(depth.shape, 2) == (2, 3) and cells.sums.shape == (2, 3)
    # top row of cells: {1,2,3} | {4} (NaN and 0 are no depth) | {5}; bottom (one pixel row): {6} | {7} | none (-1)
    np.testing.assert_array_equal(cells.sums, [[6.0, 4.0, 5.0], [6.0, 7.0, 0.0]])
    np.testing.assert_array_equal(cells.counts, [[3, 1, 1], [1, 1, 0]])
    assert cells.points == 7
    with pytest.raises(ValueError, match="cell_px"):
        cell_sums(depth, 0)


def test_prior_map_holds_each_cells_mean_at_every_pixel():
    depth = np.array([[2.0, 4.0, 10.0],
                      [0.0, 0.0, 0.0]])
    # 2-px cells: left cell mean (2 + 4) / 2 = 3, right cell (one column) 10
    np.testing.assert_array_equal(prior_map(cell_sums(depth, 2), 2, depth.shape), [[3, 3, 10], [3, 3, 10]])
    with pytest.raises(ValueError, match="does not tile"):
        prior_map(cell_sums(depth, 2), 1, depth.shape)


def test_an_empty_cell_takes_the_smallest_coarser_cell_with_points_then_the_pooled_mean():
    depth = np.zeros((4, 8))
    depth[0, 0], depth[1, 1] = 2.0, 4.0  # 2-px cell (0, 0): mean 3
    depth[3, 7] = 9.0  # 2-px cell (1, 3)
    means = filled_cell_means(cell_sums(depth, 2))  # grid 2 x 4
    # 2x coarser cells (4 px): (0, 0) covers the 2-px cells of rows 0-1, cols 0-1 -> points 2, 4 -> 3;
    # (0, 1) covers the cells of cols 2-3 -> point 9. The empty 2-px cells take their 4-px cell's mean.
    np.testing.assert_allclose(means, [[3, 3, 9, 9], [3, 3, 9, 9]])
    assert means[0, 0] == 3.0 and means[1, 3] == 9.0  # cells with points keep their own mean
    one = np.zeros((4, 8))
    one[0, 0], one[0, 7] = 2.0, 8.0
    # 1-px cells: an empty pixel falls back to its 2-px block, then its 4-px block (columns 0-3 hold the
    # point 2, columns 4-7 the point 8): no pixel needs the pooled mean
    means = filled_cell_means(cell_sums(one, 1))
    assert means[0, 0] == 2.0 and means[1, 1] == 2.0 and means[3, 3] == 2.0 and means[3, 4] == 8.0
    assert means[0, 7] == 8.0
    odd = np.zeros((3, 3))
    odd[0, 0], odd[2, 2] = 1.0, 5.0
    # 1-px grid 3x3 -> 2x grid 2x2: blocks {(0,0)}: 1 and {(2,2)}: 5, the others empty -> 4x (1 cell): pooled 3
    np.testing.assert_allclose(filled_cell_means(cell_sums(odd, 1)), [[1, 1, 3], [1, 1, 3], [3, 3, 5]])
    assert filled_cell_means(cell_sums(np.zeros((3, 3)), 1)) is None
    assert prior_map(cell_sums(np.zeros((3, 3)), 2), 2, (3, 3)) is None


def test_leave_one_cluster_out_uses_only_the_other_clusters_images():
    a = np.array([[2.0, 0.0, 6.0, 8.0]])
    b = np.array([[4.0, 4.0, 0.0, 0.0]])
    c = np.array([[10.0, 0.0, 0.0, 20.0]])
    priors = leave_one_cluster_out([a, b, c], ["x", "x", "y"], cell_px=2)
    # a and b (cluster x): only c counts: cell 0 = 10, cell 1 = 20
    np.testing.assert_allclose(priors[0], [[10, 10, 20, 20]])
    np.testing.assert_allclose(priors[1], [[10, 10, 20, 20]])
    # c (cluster y): a and b pooled per cell: cell 0 = (2 + 4 + 4) / 3, cell 1 = (6 + 8) / 2
    np.testing.assert_allclose(priors[2], [[10 / 3, 10 / 3, 7, 7]])
    # per-image leave-one-out on the same maps (each its own cluster) lets b's own cluster-mate a in
    alone = leave_one_cluster_out([a, b, c], [0, 1, 2], cell_px=2)
    # b from a and c: cell 0 = (2 + 10) / 2, cell 1 = (6 + 8 + 20) / 3
    np.testing.assert_allclose(alone[1], [[6, 6, 34 / 3, 34 / 3]])


def test_a_cell_empty_in_the_other_clusters_falls_back_even_where_the_own_cluster_has_points():
    a = np.array([[5.0, 0.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 3.0, 0.0]])
    priors = leave_one_cluster_out([a, b], ["x", "y"], cell_px=2)
    # a: only b counts; b has no point in cell 0 -> the 4-px cell (the whole row): 3
    np.testing.assert_allclose(priors[0], [[3, 3, 3, 3]])
    np.testing.assert_allclose(priors[1], [[5, 5, 5, 5]])
    # one cluster: nothing else to average
    assert leave_one_cluster_out([a, b], ["x", "x"], cell_px=2) == [None, None]


def test_dense_one_pixel_cells_and_single_frame_clusters_give_the_per_pixel_leave_one_out_mean():
    rng = np.random.default_rng(0)
    depths = [rng.uniform(1.0, 80.0, (5, 7)) for _ in range(4)]
    priors = leave_one_cluster_out(depths, list(range(4)), cell_px=1)
    for i, prior in enumerate(priors):
        others = [d for j, d in enumerate(depths) if j != i]
        np.testing.assert_allclose(prior, np.mean(others, axis=0), rtol=1e-12)


def test_cluster_sums_are_the_total_minus_the_own_cluster():
    rng = np.random.default_rng(1)
    acc = ClusterCellSums((6, 9), 3)
    maps = {k: [np.where(rng.random((6, 9)) < 0.3, rng.uniform(1, 50, (6, 9)), 0.0) for _ in range(3)]
            for k in ("p", "q", "r")}
    for k, ds in maps.items():
        for d in ds:
            acc.add(k, d)
    assert acc.clusters == ("p", "q", "r")
    direct = cell_sums(sum(maps["q"] + maps["r"]), 3)
    direct_counts = sum(cell_sums(d, 3).counts for d in maps["q"] + maps["r"])
    np.testing.assert_allclose(acc.others("p").sums, direct.sums)
    np.testing.assert_array_equal(acc.others("p").counts, direct_counts)
    assert acc.others("never-added").points == acc.total.points
    with pytest.raises(ValueError, match="is not"):
        acc.add("p", np.zeros((6, 8)))
    with pytest.raises(ValueError, match="one cluster label"):
        leave_one_cluster_out(maps["p"], ["p"], 3)


def test_pooled_prior_averages_every_map():
    a = np.array([[2.0, 0.0]])
    b = np.array([[4.0, 6.0]])
    np.testing.assert_allclose(pooled_prior([a, b], 1), [[3.0, 6.0]])
    assert pooled_prior([], 1) is None


def _per_pixel_leave_one_out(depths: list[np.ndarray], i: int) -> np.ndarray:
    """The classical estimator: per pixel the mean of the other images' GT, else their pooled mean."""
    others = [d for j, d in enumerate(depths) if j != i]
    sums, counts = sum(others), sum((d > 0).astype(int) for d in others)
    return np.where(counts > 0, sums / np.maximum(counts, 1), sums.sum() / counts.sum())


def test_cells_make_sparse_gt_usable_where_single_pixels_rarely_coincide():
    """A smooth scene seen through sparse points (0.5 % of the pixels per image): a per-pixel mean of the
    other images rarely has a point at the pixel and falls back to the pooled mean; a cell mean is close."""
    rng = np.random.default_rng(2)
    h, w = 64, 128
    truth = np.repeat(np.linspace(5.0, 40.0, h)[:, None], w, axis=1)  # depth grows down the image rows
    depths = [np.where(rng.random((h, w)) < 0.005, truth, 0.0) for _ in range(6)]
    valid = depths[0] > 0
    others = sum((d > 0).astype(int) for d in depths[1:])
    assert (others[valid] > 0).mean() < 0.1  # few of image 0's points have another image's point there

    def abs_rel(prior: np.ndarray) -> float:
        return float(np.mean(np.abs(prior[valid] - truth[valid]) / truth[valid]))

    cells = leave_one_cluster_out(depths, list(range(6)), cell_px=8)[0]
    assert abs_rel(cells) < 0.15
    assert abs_rel(_per_pixel_leave_one_out(depths, 0)) > 3 * abs_rel(cells)
    # with 1-px cells and dense GT the two estimators agree (the known answer above)
