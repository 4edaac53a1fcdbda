"""How hard the synthetic world is: figures of paired renders and ground truth (pure functions).

"Paired renders" are the same frame (geometry, pose, traffic) rendered under two conditions. Images are
RGB in [0, 1] (8-bit quantised by the caller where the dataset stores 8 bits), depth in metres (0 = no
ground truth: sky). Every figure names what it fits on which frames and what it scores.

* :func:`lookup_r2`: how much of a condition (night, rain) a per-pixel recolouring of day explains. A
  lookup table from (day RGB quantised to ``levels`` per channel, image cell of a ``cells x cells`` grid) to
  the mean target RGB is fitted on one half of the frames and scored on the other half (two folds, halves
  of whole frames, never of pixels): ``R^2 = 1 - SSE / SST`` of the target RGB, pooled over both folds,
  ``SST`` about each held-out half's own per-channel mean. 1: the condition is a recolouring of day; 0: day
  predicts nothing beyond the mean.
* :func:`low_snr_fraction`: the fraction of pixels with GT depth whose local signal is below the local
  noise, from two renders of one frame that differ only in the sensor-noise seed.
* :func:`glare_frame_fraction`: the fraction of frames with at least one blob of saturated pixels.
* :func:`reflection_dominated_fraction`, :func:`no_direct_sun_fraction`, :func:`cast_shadow_fraction`: from
  the renderer's own per-pixel decomposition (``render_view(..., diagnostics=True)``): road pixels whose
  brightness is mostly the wet road's reflection; surface pixels that get no direct sunlight; those of them
  that face the sun (cast shadows only).
* :func:`p90_depth_cv`: the spread of scene depth between frames.
* :func:`prior_abs_rel`: how well a mean-depth prior of the other clusters (leave one cluster out,
  :mod:`pipeline.data.depth_prior`) predicts each frame's depth.
"""

from __future__ import annotations

from typing import Hashable, Optional, Sequence

import cv2
import numpy as np

from pipeline.data.depth_prior import leave_one_cluster_out

#: Rec. 601 luma weights (as pipeline.translation.stats)
LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114], np.float32)
#: lookup-table resolution: day RGB levels per channel and image cells per side
LOOKUP_LEVELS = 8
LOOKUP_CELLS = 6
#: side (pixels, native resolution) of the square window of the local SNR
SNR_WINDOW_PX = 9
#: a saturated blob must cover this fraction of the frame (2e-4: 246 px of a 1280x960 frame, a disc ~18 px
#: across; 288 px of a 1600x900 one)
GLARE_MIN_BLOB_FRACTION = 2e-4
#: 8-bit full scale
FULL_SCALE = 255
#: a road pixel is reflection-dominated when the mirror gives more than this share of its radiance
REFLECTION_SHARE_THRESHOLD = 0.30
#: GT depths at or below this are not scored by the prior figure (metres; md4all's minimum depth)
PRIOR_MIN_DEPTH_M = 0.1


def luma(rgb: np.ndarray) -> np.ndarray:
    """Rec. 601 luma of ``(..., 3)`` RGB."""
    return np.asarray(rgb, np.float32) @ LUMA_WEIGHTS


def quantise_8bit(rgb: np.ndarray) -> np.ndarray:
    """``round(255 x) / 255`` of a float image clipped to [0, 1] (what an 8-bit file stores)."""
    return np.round(np.clip(rgb, 0.0, 1.0) * FULL_SCALE).astype(np.float32) / FULL_SCALE


# --------------------------------------------------------------------------------------------------
# Lookup-table R^2
# --------------------------------------------------------------------------------------------------


def lookup_keys(rgb: np.ndarray, levels: int = LOOKUP_LEVELS, cells: int = LOOKUP_CELLS) -> np.ndarray:
    """Table key of every pixel of ``(H, W, 3)`` RGB: (quantised R, G, B, cell row, cell column) as one int.

    Level ``floor(levels * v)`` (1.0 falls into the top level); cell ``floor(cells * row / H)`` and
    ``floor(cells * column / W)``."""
    h, w = rgb.shape[:2]
    q = np.clip((np.asarray(rgb) * levels).astype(np.int64), 0, levels - 1)
    colour = (q[..., 0] * levels + q[..., 1]) * levels + q[..., 2]
    cell = (np.arange(h) * cells // h)[:, None] * cells + (np.arange(w) * cells // w)[None, :]
    return colour * cells * cells + cell


def _cell_of(keys: np.ndarray, cells: int) -> np.ndarray:
    return keys % (cells * cells)


def fit_lookup(
    sources: Sequence[np.ndarray], targets: Sequence[np.ndarray], levels: int = LOOKUP_LEVELS,
    cells: int = LOOKUP_CELLS,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean target RGB per key over the pixels of the fitting frames; ``(table (K, 3), per-cell means (C, 3))``.

    Keys seen in no fitting pixel hold the mean target of their image cell (the fallback a held-out pixel
    with an unseen day colour gets); a cell without pixels, the mean of all fitting pixels."""
    n_keys, n_cells = levels**3 * cells * cells, cells * cells
    sums, counts = np.zeros((n_keys, 3)), np.zeros(n_keys)
    for src, dst in zip(sources, targets):
        k = lookup_keys(src, levels, cells).ravel()
        counts += np.bincount(k, minlength=n_keys)
        for c in range(3):
            sums[:, c] += np.bincount(k, weights=dst[..., c].ravel().astype(np.float64), minlength=n_keys)
    cell_of_key = np.arange(n_keys) % n_cells
    cell_counts = np.bincount(cell_of_key, weights=counts, minlength=n_cells)
    cell_sums = np.stack([np.bincount(cell_of_key, weights=sums[:, c], minlength=n_cells) for c in range(3)], 1)
    overall = cell_sums.sum(0) / max(cell_counts.sum(), 1)
    cell_means = np.where(cell_counts[:, None] > 0, cell_sums / np.maximum(cell_counts, 1)[:, None], overall)
    table = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], cell_means[cell_of_key])
    return table, cell_means


def predict_lookup(table: np.ndarray, source: np.ndarray, levels: int = LOOKUP_LEVELS,
                   cells: int = LOOKUP_CELLS) -> np.ndarray:
    """The table's target RGB for every pixel of a day image."""
    return table[lookup_keys(source, levels, cells)]


def _sse_sst(table: np.ndarray, sources, targets, levels: int, cells: int) -> tuple[float, float]:
    targets = [np.asarray(t, np.float64) for t in targets]
    mean = np.mean([t.reshape(-1, 3).mean(0) for t in targets], 0)  # frames are equally sized
    sse = sum(float(np.square(predict_lookup(table, s, levels, cells) - t).sum()) for s, t in zip(sources, targets))
    sst = sum(float(np.square(t - mean).sum()) for t in targets)
    return sse, sst


def lookup_r2(
    sources: Sequence[np.ndarray], targets: Sequence[np.ndarray], fold: Sequence[int], levels: int = LOOKUP_LEVELS,
    cells: int = LOOKUP_CELLS,
) -> float:
    """Held-out R^2 of the target condition predicted from day by a (colour, cell) lookup table.

    ``sources[i]`` (day) and ``targets[i]`` (e.g. night) are paired renders of frame ``i``; ``fold[i]`` (0 or
    1) puts the frame into one of two halves (by stretch of street or scene, so no held-out pixel has a
    fitted neighbour). The table is fitted on one half and scored on the other, both ways; returns
    ``1 - (SSE_0 + SSE_1) / (SST_0 + SST_1)`` over all RGB values of the held-out frames."""
    fold = np.asarray(fold)
    if set(fold.tolist()) != {0, 1}:
        raise ValueError(f"lookup_r2: need frames in both folds 0 and 1, got {sorted(set(fold.tolist()))}")
    sse = sst = 0.0
    for held in (0, 1):
        fit = [i for i in range(len(fold)) if fold[i] != held]
        score = [i for i in range(len(fold)) if fold[i] == held]
        table, _ = fit_lookup([sources[i] for i in fit], [targets[i] for i in fit], levels, cells)
        e, t = _sse_sst(table, [sources[i] for i in score], [targets[i] for i in score], levels, cells)
        sse, sst = sse + e, sst + t
    return 1.0 - sse / max(sst, 1e-12)


def halves(groups: Sequence) -> np.ndarray:
    """Fold (0/1) of each frame from its group (stretch, scene): the first half of the sorted distinct groups
    is fold 0. Frames of one group always share a fold."""
    distinct = sorted(set(groups))
    first = set(distinct[: max(1, len(distinct) // 2)])
    return np.array([0 if g in first else 1 for g in groups])


# --------------------------------------------------------------------------------------------------
# Night: local SNR, glare
# --------------------------------------------------------------------------------------------------


def local_snr(render_a: np.ndarray, render_b: np.ndarray, window: int = SNR_WINDOW_PX) -> np.ndarray:
    """Per-pixel local signal-to-noise ratio of a frame from two renders that differ only in the noise seed.

    With the two renders ``a`` and ``b`` (RGB) and a ``window x window`` box mean ``<.>``, pooled over the
    three channels (each channel value is one sample of the pixel): signal ``S = <(a + b) / 2>`` (the
    expected image; its own noise is averaged over the window) and noise ``sigma = sqrt(<(a - b)^2> / 2)``
    (the standard deviation of one render's noise: the difference of two independent draws has twice its
    variance). Returns ``S / sigma``; where the renders agree over the whole window, inf (a noise-free
    signal) or 0 when ``S`` is 0 too (nothing recorded). Both come from the images as stored (tone curve,
    clipping at 0, 8 bits): a black pixel whose noise is clipped to positive values reads ``S / sigma`` =
    0.69 (half-normal mean over standard deviation), so it still counts as below 1; a tone curve steeper
    than linear in the shadows (sRGB) raises the SNR of the stored image above that of the light."""
    a, b = np.asarray(render_a, np.float32), np.asarray(render_b, np.float32)
    box = (window, window)
    signal = cv2.blur(((a + b) / 2).mean(-1), box, borderType=cv2.BORDER_REFLECT)
    noise = np.sqrt(cv2.blur((np.square(a - b) / 2).mean(-1), box, borderType=cv2.BORDER_REFLECT))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(noise > 0, signal / noise, np.where(signal > 0, np.inf, 0.0))


def fraction_below(maps: Sequence[np.ndarray], masks: Sequence[np.ndarray], threshold: float = 1.0) -> float:
    """Fraction of the pixels of ``masks[i]`` where ``maps[i]`` is below ``threshold``, pooled over frames."""
    below = sum(int((m[k] < threshold).sum()) for m, k in zip(maps, masks))
    total = sum(int(k.sum()) for k in masks)
    return below / total if total else float("nan")


def low_snr_fraction(pairs: Sequence[tuple[np.ndarray, np.ndarray]], depths: Sequence[np.ndarray],
                     window: int = SNR_WINDOW_PX) -> float:
    """Fraction of the pixels with GT depth (``depth > 0``) whose :func:`local_snr` is below 1, pooled over the
    frames (``pairs[i]``: the two renders of frame ``i``, ``depths[i]`` its GT)."""
    return fraction_below([local_snr(a, b, window) for a, b in pairs], [d > 0 for d in depths])


def largest_saturated_blob(image_uint8: np.ndarray) -> int:
    """Pixel count of the largest 8-connected blob of pixels at 255 in all three channels."""
    sat = np.all(image_uint8 >= FULL_SCALE, axis=-1).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(sat, connectivity=8)
    return int(stats[1:, cv2.CC_STAT_AREA].max()) if n > 1 else 0


def glare_frame_fraction(images_uint8: Sequence[np.ndarray], min_blob_fraction: float = GLARE_MIN_BLOB_FRACTION
                         ) -> float:
    """Fraction of frames with a saturated blob (:func:`largest_saturated_blob`) of at least
    ``min_blob_fraction`` of the frame's pixels."""
    hits = [largest_saturated_blob(im) >= min_blob_fraction * im.shape[0] * im.shape[1] for im in images_uint8]
    return float(np.mean(hits))


# --------------------------------------------------------------------------------------------------
# From the renderer's decomposition
# --------------------------------------------------------------------------------------------------


def reflection_dominated_fraction(shares: Sequence[np.ndarray], road: Sequence[np.ndarray],
                                  threshold: float = REFLECTION_SHARE_THRESHOLD) -> float:
    """Fraction of the road pixels (``road[i]``, bool) whose reflection share (``shares[i]``: the part of the
    pixel's radiance the wet-road mirror contributes, 0..1, as the renderer reports it) exceeds
    ``threshold``, pooled over frames."""
    hits = sum(int((s[m] > threshold).sum()) for s, m in zip(shares, road))
    total = sum(int(m.sum()) for m in road)
    return hits / total if total else float("nan")


def no_direct_sun_fraction(sun_lux: Sequence[np.ndarray], surface: Sequence[np.ndarray]) -> float:
    """Fraction of the surface pixels (``surface[i]``, bool: GT depth > 0) that receive no direct sunlight
    (``sun_lux[i]`` = the sun's illuminance at the surface point, shadow rays included, is 0): cast shadows
    of opaque occluders plus surfaces facing away from the sun, pooled over frames. Foliage, which lets
    part of the sun through, does not count."""
    hits = sum(int((lx[m] <= 0).sum()) for lx, m in zip(sun_lux, surface))
    total = sum(int(m.sum()) for m in surface)
    return hits / total if total else float("nan")


def cast_shadow_fraction(sun_lux: Sequence[np.ndarray], sun_facing: Sequence[np.ndarray],
                         surface: Sequence[np.ndarray]) -> float:
    """Fraction of the surface pixels (``surface[i]``, bool: GT depth > 0) in a cast sun shadow: the surface
    faces the sun (``sun_facing[i]``: n . s > 0) yet gets no direct sunlight (``sun_lux[i]`` is 0, the shadow
    ray hit an opaque occluder), pooled over frames. Surfaces facing away from the sun are not counted (they
    are in :func:`no_direct_sun_fraction`)."""
    hits = sum(int(((lx <= 0) & f)[m].sum()) for lx, f, m in zip(sun_lux, sun_facing, surface))
    total = sum(int(m.sum()) for m in surface)
    return hits / total if total else float("nan")


# --------------------------------------------------------------------------------------------------
# Depth spread
# --------------------------------------------------------------------------------------------------


def p90_depth_cv(depths: Sequence[np.ndarray]) -> float:
    """Coefficient of variation (population std / mean) over frames of each frame's 90th-percentile GT
    depth (pixels with ``depth > 0``). 0: every frame sees the same depth range."""
    p90 = np.array([np.percentile(d[d > 0], 90) for d in depths if (d > 0).any()])
    return float(p90.std() / p90.mean())


def median_scaled_abs_rel(pred: np.ndarray, gt: np.ndarray, cap_m: float) -> Optional[float]:
    """Mean ``|r p - g| / g`` over the GT pixels with ``PRIOR_MIN_DEPTH_M < g <= cap_m``, with the per-image
    ratio ``r = median(g) / median(p)`` over the same pixels (a prior has no scale of its own); None
    without such a pixel."""
    mask = (gt > PRIOR_MIN_DEPTH_M) & (gt <= cap_m)
    if not mask.any():
        return None
    g, p = gt[mask].astype(np.float64), pred[mask].astype(np.float64)
    r = np.median(g) / np.median(p)
    return float(np.mean(np.abs(r * p - g) / g))


def prior_abs_rel(depths: Sequence[np.ndarray], clusters: Sequence[Hashable], cell_px: int, cap_m: float
                  ) -> tuple[Optional[float], int]:
    """Mean over frames of :func:`median_scaled_abs_rel` of the leave-one-cluster-out, cell-averaged mean-depth
    prior (:func:`pipeline.data.depth_prior.leave_one_cluster_out` on ``depths`` themselves, ``cell_px`` cells)
    against each frame's depth; ``(figure, frames scored)``. Frames whose other clusters hold no depth are
    not scored (a single cluster: ``(None, 0)``)."""
    priors = leave_one_cluster_out(list(depths), list(clusters), cell_px)
    scores = [median_scaled_abs_rel(p, d, cap_m) for p, d in zip(priors, depths) if p is not None]
    scores = [s for s in scores if s is not None]
    return (float(np.mean(scores)) if scores else None), len(scores)
