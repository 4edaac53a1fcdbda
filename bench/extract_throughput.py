"""Throughput of the RobotCar image path (``promptmono extract robotcar``) against two references.

On the same N frames of a RobotCar root, single process, ms per frame:

(a) ``sdk_style``: a straightforward re-implementation of the RobotCar SDK's per-frame path
    (docs/reference/raw_formats.md §A4/A5: bilinear demosaic, then ``scipy.ndimage.map_coordinates(order=1)`` per
    channel over the whole 1280x960 LUT), written here in numpy (no SDK / colour-demosaicing code), followed by the same
    crop / INTER_AREA resize / PNG encode as ours;
(b) ``ours``: :func:`pipeline.data.robotcar.image_processing.process_frame`'s steps (OpenCV demosaic, one remap of
    the LUT composed with the crop, resize, fast PNG), and ``ours_exact`` (full-crop remap then resize);
(c) ``bare``: PNG decode of the raw frame + encode of a 512x256 RGB image (the frame's processed output,
    same encoder settings): the I/O floor any extractor pays.

Plus the extractor end to end (:func:`run_extract`, all frames of the root, GT included) with ``--workers``.
Figures go to stdout and to ``--out`` (JSON). Run on an idle machine; the load average is recorded.

    .venv/bin/python bench/extract_throughput.py [--root data/raw/synthetic/robotcar] [--frames 40]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pipeline.config import RobotCarExtractConfig  # noqa: E402
from pipeline.data.robotcar import extract as ex  # noqa: E402
from pipeline.data.robotcar import image_processing as improc  # noqa: E402
from pipeline.data.robotcar.inputs import load_camera  # noqa: E402

DEFAULT_ROOT = REPO / "data" / "raw" / "synthetic" / "robotcar"
DEFAULT_OUT = REPO / "bench" / "results" / "extract_throughput.json"
MS = 1e3
#: 3x3 bilinear interpolation kernels: green from its 4 neighbours, red/blue from 2 or 4 neighbours.
GREEN_KERNEL = np.array([[0, 1, 0], [1, 4, 1], [0, 1, 0]], dtype=np.float32) / 4
RED_BLUE_KERNEL = np.array([[1, 2, 1], [2, 4, 2], [1, 2, 1]], dtype=np.float32) / 4
GOAL_VS_SDK = 20.0
GOAL_VS_BARE = 1.5


def _repo_relative(path: Path) -> str:
    """``path`` relative to the repository when it lies inside it (results name no machine's paths)."""
    resolved = path.resolve()
    return str(resolved.relative_to(REPO)) if resolved.is_relative_to(REPO) else str(path)


# ---------------------------------------------------------------------------------------------------------
# (a) SDK-style path, in numpy/scipy
# ---------------------------------------------------------------------------------------------------------


def _conv3x3(plane: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """3x3 correlation with mirrored borders (``reflect`` keeps the Bayer parity at the edges)."""
    p = np.pad(plane, 1, mode="reflect")
    h, w = plane.shape
    out = np.zeros_like(plane)
    for dy in range(3):
        for dx in range(3):
            if kernel[dy, dx]:
                out += kernel[dy, dx] * p[dy : dy + h, dx : dx + w]
    return out


def bilinear_demosaic_gbrg(mosaic: np.ndarray) -> np.ndarray:
    """GBRG mosaic (row 0: G B, row 1: R G; docs/reference/raw_formats.md §A4) -> float32 RGB by bilinear
    interpolation."""
    x = mosaic.astype(np.float32)
    r, g, b = (np.zeros_like(x) for _ in range(3))
    g[0::2, 0::2] = x[0::2, 0::2]
    g[1::2, 1::2] = x[1::2, 1::2]
    b[0::2, 1::2] = x[0::2, 1::2]
    r[1::2, 0::2] = x[1::2, 0::2]
    return np.stack([_conv3x3(r, RED_BLUE_KERNEL), _conv3x3(g, GREEN_KERNEL), _conv3x3(b, RED_BLUE_KERNEL)], -1)


def sdk_style_frame(data: np.ndarray, lut_xy: tuple[np.ndarray, np.ndarray], setting) -> bytes:
    mosaic = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    rgb = bilinear_demosaic_gbrg(mosaic)
    coords = np.stack([lut_xy[1], lut_xy[0]])  # (row, col) for map_coordinates
    und = np.stack([ndimage.map_coordinates(rgb[..., c], coords, order=1, cval=0.0) for c in range(3)], -1)
    und = np.clip(np.round(und), 0, 255).astype(np.uint8)
    x0, y0, w, h = setting.crop
    small = cv2.resize(und[y0 : y0 + h, x0 : x0 + w], setting.size, interpolation=cv2.INTER_AREA)
    return improc.encode_png(small[..., ::-1])


# ---------------------------------------------------------------------------------------------------------
# (b) ours and (c) bare
# ---------------------------------------------------------------------------------------------------------


def ours_frame(data: np.ndarray, maps: improc.CropMaps) -> bytes:
    mosaic = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    return improc.encode_png(improc.process_mosaic(mosaic, maps))


def bare_frame(data: np.ndarray, encoded_like: np.ndarray) -> bytes:
    cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    return improc.encode_png(encoded_like)


def time_per_frame(fn, items: list, repeats: int) -> float:
    """Best of ``repeats`` passes over ``items``: ms per item."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for item in items:
            fn(item)
        best = min(best, (time.perf_counter() - start) / len(items))
    return best * MS


# ---------------------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=DEFAULT_ROOT, help="RobotCar root (read only)")
    ap.add_argument("--frames", type=int, default=40, help="frames timed for (b) and (c)")
    ap.add_argument("--sdk-frames", type=int, default=8, help="frames timed for (a) (slow)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--setting", default="M")
    ap.add_argument("--workers", type=int, default=2, help="workers of the end-to-end run")
    ap.add_argument("--skip-end-to-end", action="store_true")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)

    cv2.setNumThreads(1)
    cfg = RobotCarExtractConfig()
    setting = ex.select_setting(cfg, args.setting)
    camera = load_camera(args.root)
    run = sorted(cfg.runs)[0]
    pngs = sorted((args.root / run / "stereo" / "left").glob("*.png"))[: args.frames]
    datas = [np.fromfile(p, dtype=np.uint8) for p in pngs]
    maps = improc.crop_maps(camera.map_x, camera.map_y, setting)
    maps_exact = improc.crop_maps(camera.map_x, camera.map_y, setting, exact=True)
    processed = [improc.process_mosaic(cv2.imdecode(d, cv2.IMREAD_UNCHANGED), maps) for d in datas]
    load_before = os.getloadavg()

    sdk_items = datas[: args.sdk_frames]
    ms = {
        "sdk_style": time_per_frame(lambda d: sdk_style_frame(d, (camera.map_x, camera.map_y), setting), sdk_items, 1),
        "ours": time_per_frame(lambda d: ours_frame(d, maps), datas, args.repeats),
        "ours_exact": time_per_frame(lambda d: ours_frame(d, maps_exact), datas, args.repeats),
        "bare": time_per_frame(lambda i: bare_frame(datas[i], processed[i]), list(range(len(datas))), args.repeats),
        "decode_only": time_per_frame(lambda d: cv2.imdecode(d, cv2.IMREAD_UNCHANGED), datas, args.repeats),
    }
    # Agreement of the two implementations (different demosaic/interpolation code, same geometry).
    sdk_img = cv2.imdecode(np.frombuffer(sdk_style_frame(datas[0], (camera.map_x, camera.map_y), setting), np.uint8), 1)
    agreement = float(np.abs(sdk_img.astype(np.int16) - processed[0]).mean())

    end_to_end = None
    if not args.skip_end_to_end:
        with tempfile.TemporaryDirectory(prefix="extract_bench_") as tmp:
            summary = ex.run_extract(cfg, args.root, args.setting, Path(tmp) / "out", args.workers, progress=False)
        end_to_end = {
            "workers": args.workers,
            "frames": summary["frames"],
            "test_gt_maps": sum(r["test"] for r in summary["runs"].values()),
            "seconds": summary["seconds"],
            "frames_per_s": summary["frames_per_second"],
        }
    result = {
        "root": _repo_relative(args.root),
        "setting": args.setting,
        "frames_timed": len(datas),
        "sdk_frames_timed": len(sdk_items),
        "ms_per_frame_single_process": {k: round(v, 3) for k, v in ms.items()},
        "ratios": {
            "sdk_style_over_ours": round(ms["sdk_style"] / ms["ours"], 2),
            "ours_over_bare": round(ms["ours"] / ms["bare"], 3),
            "ours_exact_over_bare": round(ms["ours_exact"] / ms["bare"], 3),
            "goal_sdk_style_over_ours_at_least": GOAL_VS_SDK,
            "goal_ours_over_bare_at_most": GOAL_VS_BARE,
        },
        "sdk_vs_ours_mean_abs_diff_grey_levels": round(agreement, 3),
        "end_to_end": end_to_end,
        "machine": {
            "cpus": os.cpu_count(),
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in os.getloadavg()],
            "python": platform.python_version(),
            "opencv": cv2.__version__,
            "numpy": np.__version__,
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    for k, v in result["ms_per_frame_single_process"].items():
        print(f"{k:>12}: {v:8.2f} ms/frame")
    r = result["ratios"]
    print(f"sdk_style / ours = {r['sdk_style_over_ours']}x (goal >= {GOAL_VS_SDK}x)")
    print(f"ours / bare = {r['ours_over_bare']}x, exact path {r['ours_exact_over_bare']}x (goal <= {GOAL_VS_BARE}x)")
    if end_to_end:
        print(
            f"end to end: {end_to_end['frames']} frames + {end_to_end['test_gt_maps']} GT maps in "
            f"{end_to_end['seconds']} s = {end_to_end['frames_per_s']} frames/s with {args.workers} workers"
        )
    print(
        f"load average before/after: {result['machine']['load_average_before']} / "
        f"{result['machine']['load_average_after']}; written {args.out}"
    )
    return result


if __name__ == "__main__":
    main()
