"""Cross-check a written synthetic nuScenes tree with the OFFICIAL devkit (docs/reference/raw_formats.md §B2, B5, B6,
C2.6).

``devkit_projection_check`` loads the tree with ``nuscenes.nuscenes.NuScenes``, projects every sample's
LIDAR_TOP keyframe into its CAM_FRONT keyframe with ``NuScenesExplorer.map_pointcloud_to_image`` (the
devkit's own 5-step chain, B5) and compares the projected lidar depth with the ground-truth depth map
that the writer stored for that image. It also checks the file set (``verify_setup``), the
sample/sample_data chains (B3), the official split membership (B6) and the description-based condition
rule (B6).

Pixel lookup: the devkit returns ``(u, v) = (K p / z)[:2]`` with integer coordinates at pixel *centres*
(``cx, cy`` are in that convention), and the writer stores ``depth[v, u]`` as the depth through pixel
centre ``(u, v)``. The pixel whose centre is nearest to a projected point is therefore
``(rint(u), rint(v))``: the pixel that contains the point. The devkit keeps only ``1 < u < W - 1`` and
``1 < v < H - 1`` (B5), so the rounded index is always inside the image. Interpolating between pixels
would blend foreground and background depths across occlusion edges (and the 0 = invalid marker);
nearest-pixel lookup only leaves the depth change within half a pixel on slanted surfaces (the ground),
which is small and shrinks with distance from the horizon.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.data.depth_png import decode_depth_png
from pipeline.data.nuscenes.conditions import condition_from_description
from pipeline.synthetic.nuscenes_format import (
    CAM_CHANNEL,
    DEFAULT_VERSION,
    LIDAR_CHANNEL,
    SCENES_JSON,
    depth_filename,
    official_split_scenes,
)

PERCENTILE_HIGH = 90.0  # reported upper percentile of the relative depth error
MIN_DIST_M = 1.0  # map_pointcloud_to_image default (B5)


def _quiet(fn, *args, **kwargs):
    """Run ``fn`` with its stdout/stderr (devkit prints, tqdm bars) captured."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return fn(*args, **kwargs)


def missing_files(nusc) -> list[str]:
    """The check of the devkit's ``nuscenes/tests/assert_download.py::verify_setup`` (B2), listing every missing file:
    each sample_data ``filename`` and each map ``filename`` must exist under the dataroot."""
    paths = [sd["filename"] for sd in nusc.sample_data] + [m["filename"] for m in nusc.map]
    return [p for p in paths if not os.path.exists(os.path.join(nusc.dataroot, p))]


def run_verify_setup(nusc) -> tuple[str, list[str]]:
    """``(which, missing)``: the devkit's ``verify_setup`` if importable ('devkit'), else our equivalent
    ('builtin'). ``verify_setup`` stops at the first missing file, so on failure we list them all."""
    try:
        from nuscenes.tests.assert_download import verify_setup
    except ImportError:
        return "builtin", missing_files(nusc)
    try:
        _quiet(verify_setup, nusc)
    except AssertionError:
        return "devkit", missing_files(nusc) or ["verify_setup failed"]
    return "devkit", []


def chain_errors(nusc) -> list[str]:
    """Structural checks of B3/C2.3: the sample chain of every scene (first/last tokens, nbr_samples,
    prev/next reciprocity, increasing time) and, per scene and channel, the sample_data chain through
    keyframes and sweeps: keyframes point at their own sample, sweeps at the next sample."""
    errors: list[str] = []
    scene_of_sample = {s["token"]: s["scene_token"] for s in nusc.sample}
    seen: set[str] = set()
    for scene in nusc.scene:
        name = scene["name"]
        tokens, tok, prev = [], scene["first_sample_token"], ""
        while tok:
            s = nusc.get("sample", tok)
            if s["prev"] != prev:
                errors.append(f"{name}: sample {tok} prev is {s['prev']!r}, expected {prev!r}")
            if tokens and s["timestamp"] <= nusc.get("sample", tokens[-1])["timestamp"]:
                errors.append(f"{name}: sample timestamps not increasing at {tok}")
            if s["scene_token"] != scene["token"]:
                errors.append(f"{name}: sample {tok} has another scene_token")
            tokens.append(tok)
            prev, tok = tok, s["next"]
            if len(tokens) > len(nusc.sample):
                errors.append(f"{name}: sample chain loops")
                break
        if not tokens or tokens[-1] != scene["last_sample_token"]:
            errors.append(f"{name}: last_sample_token does not end the chain")
        if len(tokens) != scene["nbr_samples"]:
            errors.append(f"{name}: nbr_samples {scene['nbr_samples']} != chain length {len(tokens)}")
        if len(tokens) != sum(1 for t in scene_of_sample.values() if t == scene["token"]):
            errors.append(f"{name}: chain does not reach every sample of the scene")
        if not tokens:
            continue
        for channel in (CAM_CHANNEL, LIDAR_CHANNEL):
            if channel not in nusc.get("sample", tokens[0])["data"]:
                errors.append(f"{name}: first sample has no {channel} keyframe")
                continue
            # Walk back to the first sample_data of this channel, then forwards to the end.
            tok = nusc.get("sample", tokens[0])["data"][channel]
            while nusc.get("sample_data", tok)["prev"]:
                tok = nusc.get("sample_data", tok)["prev"]
            chain = []
            while tok:
                chain.append(nusc.get("sample_data", tok))
                tok = chain[-1]["next"]
                if len(chain) > len(nusc.sample_data):
                    errors.append(f"{name}/{channel}: sample_data chain loops")
                    break
            keyframes = [sd for sd in chain if sd["is_key_frame"]]
            if [sd["sample_token"] for sd in keyframes] != tokens:
                errors.append(f"{name}/{channel}: keyframes do not match the samples one to one, in order")
            for i, sd in enumerate(chain):
                seen.add(sd["token"])
                if i and (sd["prev"] != chain[i - 1]["token"] or sd["timestamp"] <= chain[i - 1]["timestamp"]):
                    errors.append(f"{name}/{channel}: bad prev/time at {sd['token']}")
                if sd["channel"] != channel:
                    errors.append(f"{name}/{channel}: {sd['token']} is on channel {sd['channel']}")
                if sd["is_key_frame"]:
                    if nusc.get("sample", sd["sample_token"])["data"].get(channel) != sd["token"]:
                        errors.append(f"{name}/{channel}: keyframe {sd['token']} is not its sample's data")
                else:
                    following = next((k for k in chain[i + 1 :] if k["is_key_frame"]), None)
                    if following is None or sd["sample_token"] != following["sample_token"]:
                        errors.append(f"{name}/{channel}: sweep {sd['token']} does not point at the next sample")
    unvisited = {sd["token"] for sd in nusc.sample_data} - seen
    if unvisited:
        errors.append(f"{len(unvisited)} sample_data records are on no chain")
    return errors


def split_and_condition_errors(nusc, scenes_gt: Mapping[str, Mapping] | None) -> tuple[dict, list[str], list[str]]:
    """``(official split per scene name, split errors, condition errors)`` (B6).

    The split of a scene is the official ``create_splits_scenes()`` list ('train' or 'val') that holds its
    name. It must equal the split in ``synthetic_gt/scenes.json`` when that file is given, and the
    condition derived from ``scene.description`` must equal the recorded condition.
    """
    official = official_split_scenes()
    membership: dict[str, str | None] = {}
    split_err: list[str] = []
    cond_err: list[str] = []
    for scene in nusc.scene:
        name = scene["name"]
        hits = [s for s in ("train", "val") if name in official[s]]
        membership[name] = hits[0] if len(hits) == 1 else None
        if membership[name] is None:
            split_err.append(f"{name}: in official splits {hits}, expected exactly one of train/val")
        gt = (scenes_gt or {}).get(name)
        if scenes_gt is not None and gt is None:
            split_err.append(f"{name}: not listed in {SCENES_JSON}")
            continue
        if gt is None:
            continue
        if gt["split"] != membership[name]:
            split_err.append(f"{name}: recorded split {gt['split']!r}, official {membership[name]!r}")
        derived = condition_from_description(scene["description"])
        if derived != gt["condition"]:
            cond_err.append(f"{name}: description gives {derived!r}, recorded {gt['condition']!r}")
    if scenes_gt is not None:
        extra = sorted(set(scenes_gt) - set(membership))
        split_err += [f"{n}: in {SCENES_JSON} but not in the scene table" for n in extra]
    return membership, split_err, cond_err


def projection_errors(nusc, sample: Mapping, dataroot: Path) -> tuple[np.ndarray, int]:
    """Relative errors ``|gt - d| / gt`` of one sample's LIDAR_TOP keyframe projected into its CAM_FRONT
    keyframe by the devkit (B5), at the nearest pixel centres; also the count of points that landed on
    invalid ground truth (gt == 0)."""
    cam_token = sample["data"][CAM_CHANNEL]
    points, depth_lidar, _ = nusc.explorer.map_pointcloud_to_image(
        pointsensor_token=sample["data"][LIDAR_CHANNEL], camera_token=cam_token, min_dist=MIN_DIST_M
    )
    gt_map = decode_depth_png(dataroot / depth_filename(cam_token))
    u = np.rint(points[0]).astype(np.int64)
    v = np.rint(points[1]).astype(np.int64)
    gt = np.asarray(gt_map[v, u], dtype=np.float64)
    valid = gt > 0
    rel = np.abs(gt[valid] - depth_lidar[valid]) / gt[valid]
    return rel, int((~valid).sum())


def devkit_projection_check(
    dataroot: str | os.PathLike, version: str = DEFAULT_VERSION, max_samples: int | None = None
) -> dict[str, Any]:
    """Load ``dataroot`` with the official devkit and cross-check it (see the module docstring).

    Returns a JSON-able dict: ``median_rel_error``, ``p90_rel_error``, ``max_rel_error``, ``n_points``
    (points compared), ``n_points_invalid_gt``, ``n_samples``, ``per_sample`` (token, scene, n_points,
    median), ``verify_setup`` ('devkit'|'builtin'), ``missing_files``, ``missing_depth``,
    ``chain_errors``, ``scene_splits`` (name -> official split), ``split_errors``, ``condition_errors``
    and ``structure_ok`` (no file, chain, split or condition error). Samples are taken in (scene name,
    time) order; ``max_samples`` limits how many are projected.
    """
    from nuscenes.nuscenes import NuScenes

    root = Path(dataroot)
    nusc = _quiet(NuScenes, version=version, dataroot=str(root), verbose=False)
    which, missing = run_verify_setup(nusc)
    cam_tokens = [sd["token"] for sd in nusc.sample_data if sd["channel"] == CAM_CHANNEL]
    missing_depth = [t for t in cam_tokens if not (root / depth_filename(t)).exists()]

    gt_path = root / SCENES_JSON
    scenes_gt = {s["name"]: s for s in json.loads(gt_path.read_text())["scenes"]} if gt_path.exists() else None
    membership, split_err, cond_err = split_and_condition_errors(nusc, scenes_gt)
    chains = chain_errors(nusc)

    scene_name = {s["token"]: s["name"] for s in nusc.scene}
    samples = sorted(nusc.sample, key=lambda s: (scene_name[s["scene_token"]], s["timestamp"]))
    if max_samples is not None:
        samples = samples[:max_samples]
    all_rel, per_sample, n_invalid = [], [], 0
    for s in samples:
        if s["data"].get(CAM_CHANNEL) in missing_depth:
            continue
        rel, invalid = _quiet(projection_errors, nusc, s, root)
        n_invalid += invalid
        all_rel.append(rel)
        per_sample.append(
            {
                "sample_token": s["token"],
                "scene": scene_name[s["scene_token"]],
                "n_points": int(rel.size),
                "median_rel_error": float(np.median(rel)) if rel.size else None,
            }
        )
    rel = np.concatenate(all_rel) if all_rel else np.zeros(0)
    stat = (lambda f: float(f(rel))) if rel.size else (lambda f: None)
    return {
        "median_rel_error": stat(np.median),
        "p90_rel_error": stat(lambda r: np.percentile(r, PERCENTILE_HIGH)),
        "max_rel_error": stat(np.max),
        "n_points": int(rel.size),
        "n_points_invalid_gt": n_invalid,
        "n_samples": len(per_sample),
        "per_sample": per_sample,
        "verify_setup": which,
        "missing_files": missing,
        "missing_depth": missing_depth,
        "chain_errors": chains,
        "scene_splits": membership,
        "split_errors": split_err,
        "condition_errors": cond_err,
        "structure_ok": not (missing or missing_depth or chains or split_err or cond_err),
    }
