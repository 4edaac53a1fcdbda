"""Named evaluation presets: which GT pixels count, when the median ratio is taken, how p is clamped.

The published tables do not share one order of operations (``docs/reference/datasets.md`` §1.7, §2.5),
and the order changes the numbers (the ratio is taken over different pixels). Each preset below restates
one repository's evaluation; none of their code is copied.

``robotcar_adds`` — ADDS (LINA-lln/ADDS-DepthNet ``evaluate_depth.py``; PaddleVideo ``adds_head.py``;
docs/reference/datasets.md §1.7), the protocol of paper Table 1's M rows (Monodepth2, ADDS, Ours at 40 / 60 m):

1. GT = the 16-bit PNG / 256 cropped like the network input (ADDS: rows 160:800, setting ``M``), full res;
2. predicted scaled disparity resized to the GT size with cv2 bilinear, depth = 1 / disparity;
3. mask ``gt > 0`` only; ratio = median(gt) / median(pred) over **all** of those pixels (no cap yet);
4. pred clamped to ``[1e-3, 80]`` (Monodepth2's MIN_DEPTH / MAX_DEPTH, kept by ADDS);
5. only then keep ``gt <= cap`` (inclusive: ADDS ``mask2 = gt_depth <= 60``; PaddleVideo ``max_gt_depth``).

``robotcar_rnw`` — RNW / STEPS (w2kun/RNW and ucaszyp/STEPS ``evaluation/eval_robotcar.py``,
``test_robotcar_disp.py``; docs/reference/datasets.md §1.7), paper Table 1's M* rows (RNW, STEPS, Ours R50 at 60 m):

1. GT centre-cropped to 1152x640 (x0 = 64, y0 = 160): the extraction setting ``Mstar``; frames extracted
   with another crop are refused (the numbers would not be comparable);
2. predicted depth resized to the GT size with cv2 **nearest** (the same on depth or disparity);
3. mask ``1e-5 < gt < cap`` (cap applied **before** scaling); ratio over those pixels;
4. pred clipped to ``[1e-5, cap]``.

``nuscenes_md4all`` — md4all (md4all/md4all ``evaluation/evaluator.py``, ``utils/depth.py``
``compute_depth_metrics``; docs/reference/datasets.md §2.5), paper Table 2:

1. GT = the single LIDAR_TOP sweep at the full 1600x900 (no crop);
2. predicted **depth** bilinearly upsampled to 900x1600 with ``align_corners=True`` (torch);
3. mask ``0.1 < gt < cap`` (cap 80); images without a valid pixel are skipped; ratio over those pixels
   (md4all's ``_gt`` variant; the velocity-supervised rows use no ratio: ``eval.scaling: none``);
4. pred clamped to ``[0.1, cap]``.

``scaling = "none"`` skips the ratio in every preset (ratio 1.0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional

import numpy as np

from pipeline.evaluation.metrics import Selection, median_ratio, scored, standard_selection

Scaling = Literal["median", "none"]
#: how the network-resolution prediction is brought to the GT resolution (pipeline.evaluation.inference)
Resize = Literal["disparity_bilinear", "nearest", "depth_bilinear_aligned"]

#: ADDS/Monodepth2 evaluate_depth.py clamp range (MIN_DEPTH, MAX_DEPTH)
ADDS_CLAMP_M = (1e-3, 80.0)
#: RNW eval_robotcar.py --min_depth default
RNW_MIN_DEPTH_M = 1e-5
#: md4all config EVALUATION.DEPTH.MIN_DEPTH
MD4ALL_MIN_DEPTH_M = 0.1
#: RNW/STEPS centre crop of the undistorted 1280x960 image: [x0, y0, w, h]
#: (docs/reference/datasets.md §1.6, setting Mstar)
RNW_CROP = (64, 160, 1152, 640)
#: ADDS crop (setting M)
ADDS_CROP = (0, 160, 1280, 640)


class ProtocolError(ValueError):
    """Frames or settings that a protocol cannot evaluate faithfully."""


@dataclass(frozen=True)
class Protocol:
    name: str
    dataset: str  # the dataset it is defined for
    order: Literal["scale_then_cap", "cap_then_scale"]
    min_depth: float  # GT lower bound (strict) and clamp minimum for cap_then_scale
    resize: Resize
    source: str  # where it is defined (repository: file; docs/reference/datasets.md section)
    crop: Optional[tuple[int, int, int, int]] = None  # the crop of the published protocol
    crop_required: bool = False  # refuse frames extracted with another crop
    clamp: Optional[tuple[float, float]] = None  # scale_then_cap: fixed clamp range (independent of the cap)

    def check_crop(self, crop: Optional[tuple[int, ...]]) -> None:
        """ProtocolError when the protocol needs its crop and the frames were extracted with another one."""
        if self.crop_required and (crop is None or tuple(crop) != self.crop):
            raise ProtocolError(
                f"protocol {self.name} needs frames extracted with the crop {list(self.crop)} (setting Mstar), "
                f"got {None if crop is None else list(crop)}; re-extract with extract.robotcar.setting=Mstar or "
                "pick eval.protocols.robotcar=robotcar_adds"
            )

    def crop_matches(self, crop: Optional[tuple[int, ...]]) -> bool:
        return self.crop is None or (crop is not None and tuple(crop) == self.crop)


PROTOCOLS: dict[str, Protocol] = {
    p.name: p
    for p in (
        Protocol(
            name="robotcar_adds", dataset="robotcar", order="scale_then_cap", min_depth=0.0,
            resize="disparity_bilinear", clamp=ADDS_CLAMP_M, crop=ADDS_CROP,
            source="ADDS evaluate_depth.py (LINA-lln/ADDS-DepthNet), PaddleVideo adds_head.py; "
                   "docs/reference/datasets.md §1.7",
        ),
        Protocol(
            name="robotcar_rnw", dataset="robotcar", order="cap_then_scale", min_depth=RNW_MIN_DEPTH_M,
            resize="nearest", crop=RNW_CROP, crop_required=True,
            source="RNW / STEPS evaluation/eval_robotcar.py (w2kun/RNW, ucaszyp/STEPS); "
                   "docs/reference/datasets.md §1.7",
        ),
        Protocol(
            name="nuscenes_md4all", dataset="nuscenes", order="cap_then_scale", min_depth=MD4ALL_MIN_DEPTH_M,
            resize="depth_bilinear_aligned",
            source="md4all evaluation/evaluator.py + utils/depth.py compute_depth_metrics; "
                   "docs/reference/datasets.md §2.5",
        ),
    )
}


def get_protocol(name: str, dataset: Optional[str] = None) -> Protocol:
    """The preset ``name``; ProtocolError if unknown or defined for another dataset."""
    if name not in PROTOCOLS:
        raise ProtocolError(f"eval.protocols: unknown protocol {name!r}; known: {sorted(PROTOCOLS)}")
    protocol = PROTOCOLS[name]
    if dataset is not None and protocol.dataset != dataset:
        fitting = sorted(n for n, p in PROTOCOLS.items() if p.dataset == dataset)
        raise ProtocolError(f"eval.protocols.{dataset}: protocol {name!r} is defined for {protocol.dataset}, "
                            f"not {dataset}; use one of {fitting}")
    return protocol


def _adds_selection(gt: np.ndarray, pred: np.ndarray, protocol: Protocol, cap: float,
                    median_scaling: bool) -> Optional[Selection]:
    """ADDS order (module docstring): ratio over every GT pixel, fixed clamp, then ``gt <= cap``."""
    g = np.asarray(gt, dtype=np.float64)
    p = np.asarray(pred, dtype=np.float64)
    if g.shape != p.shape:
        raise ValueError(f"GT {g.shape} and prediction {p.shape} must have the same shape")
    valid = g > protocol.min_depth
    if not valid.any():
        return None
    g, p = g[valid], p[valid]
    if not (np.all(np.isfinite(p)) and np.all(p > 0)):
        raise ValueError("predicted depth must be finite and > 0 on the valid pixels")
    ratio = median_ratio(g, p) if median_scaling else 1.0
    p = np.clip(p * ratio, *protocol.clamp)
    keep = g <= cap
    if not keep.any():
        return None
    return Selection(gt=g[keep], pred=p[keep], ratio=ratio)


def select_pixels(gt: np.ndarray, pred_depth: np.ndarray, protocol: Protocol, cap: float,
                  scaling: Scaling) -> Optional[Selection]:
    """The scored pixels of one image under ``protocol`` at ``cap`` (None: no valid pixel)."""
    if scaling not in ("median", "none"):
        raise ValueError(f"scaling must be 'median' or 'none', got {scaling!r}")
    median = scaling == "median"
    if protocol.order == "scale_then_cap":
        return _adds_selection(gt, pred_depth, protocol, cap, median)
    return standard_selection(gt, pred_depth, protocol.min_depth, cap, median)


def evaluate_image(gt: np.ndarray, pred_depth: np.ndarray, protocol: Protocol | str, cap: float,
                   scaling: Scaling) -> Optional[dict]:
    """Metrics (+ ``ratio``, ``valid_pixels``) of one image; ``pred_depth`` is already at the GT resolution."""
    if isinstance(protocol, str):
        protocol = get_protocol(protocol)
    selection = select_pixels(gt, pred_depth, protocol, cap, scaling)
    return None if selection is None else scored(selection)
