"""Contact sheet of the written synthetic trees: rows day-clear / night / day-rain, columns
nuScenes image | depth | RobotCar image (read back through the RobotCar reader) | depth."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from pipeline.data.depth_png import decode_depth_png
from pipeline.data.robotcar import raw as rc_raw
from pipeline.synthetic import nuscenes_format as nf

_CELL = (480, 270)  # width, height of one cell
_CONDITIONS = ("day-clear", "night", "day-rain")


def colour_depth(depth: np.ndarray, max_depth: float = 80.0) -> np.ndarray:
    """Log-depth colour map (BGR uint8, near = bright), black where depth is 0 (no ground truth)."""
    valid = depth > 0
    norm = np.clip(1.0 - np.log(np.maximum(depth, 1.0)) / np.log(max_depth), 0, 1)
    img = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_MAGMA)
    img[~valid] = 0
    return img


def _fit(img: np.ndarray) -> np.ndarray:
    return cv2.resize(img, _CELL, interpolation=cv2.INTER_AREA)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    return img


def _nuscenes_cells(root: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A val keyframe (paired across conditions) per condition."""
    ns = root / "nuscenes"
    scenes = {s["name"]: s for s in json.loads((ns / nf.SCENES_JSON).read_text())["scenes"]}
    sd = json.loads((ns / nf.DEFAULT_VERSION / "sample_data.json").read_text())
    scene_rows = {s["token"]: s for s in json.loads((ns / nf.DEFAULT_VERSION / "scene.json").read_text())}
    samples = {s["token"]: s for s in json.loads((ns / nf.DEFAULT_VERSION / "sample.json").read_text())}
    cells = {}
    for name, info in sorted(scenes.items()):
        cond = info["condition"]
        if info["split"] != "val" or cond in cells:
            continue
        scene_token = [t for t, s in scene_rows.items() if s["name"] == name][0]
        cams = [
            r
            for r in sd
            if r["is_key_frame"]
            and r["filename"].startswith("samples/CAM_FRONT")
            and samples[r["sample_token"]]["scene_token"] == scene_token
        ]
        cams.sort(key=lambda r: r["timestamp"])
        row = cams[len(cams) // 2]
        img = cv2.imread(str(ns / row["filename"]), cv2.IMREAD_COLOR)
        depth = decode_depth_png(ns / nf.depth_filename(row["token"]))
        cells[cond] = (_label(_fit(img), f"nuScenes {name} {cond}"), _fit(colour_depth(depth)))
    return cells


def _robotcar_cells(root: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The first test-chunk frame of each run (same pose in both runs)."""
    rc = root / "robotcar"
    model = rc_raw.read_camera_model(rc / "models")
    map_x, map_y = rc_raw.read_distortion_lut(model.lut_path, 1280, 960)
    summary = json.loads((root / "synthetic_summary.json").read_text())
    cells = {}
    for run, info in summary["robotcar"].items():
        ts = rc_raw.read_timestamps(rc / run / "stereo.timestamps")
        t = int(ts[ts[:, 1] == ts[:, 1].max()][0, 0])
        rgb = rc_raw.load_stereo_image(rc / run / "stereo" / "left" / f"{t}.png", map_x, map_y)
        depth = decode_depth_png(rc / run / "synthetic_gt" / "depth" / f"{t}.png")
        cells[info["condition"]] = (_label(_fit(rgb[..., ::-1]), f"RobotCar {run}"), _fit(colour_depth(depth)))
    return cells


def write_preview(root: Path) -> Path:
    ns, rc = _nuscenes_cells(root), _robotcar_cells(root)
    blank = np.zeros((_CELL[1], _CELL[0], 3), np.uint8)
    rows = []
    for cond in _CONDITIONS:
        a = ns.get(cond, (_label(blank, f"nuScenes: no {cond}"), blank))
        b = rc.get(cond, (_label(blank, f"RobotCar: no {cond} run"), blank))
        rows.append(np.concatenate([a[0], a[1], b[0], b[1]], 1))
    sheet = np.concatenate(rows, 0)
    path = root / "preview.png"
    cv2.imwrite(str(path), sheet)
    return path
