"""`promptmono synth`: render the synthetic driving world into real RobotCar and nuScenes raw trees."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import ParamsOption, SetOption, fail, load, write_metrics


def synth(
    out: Annotated[Path, typer.Option(help="Output root; gets robotcar/ and nuscenes/ (replaced atomically).")],
    profile: Annotated[Optional[str], typer.Option(help="Profile from synth.profiles (tiny, default, ...).")] = None,
    seed: Annotated[Optional[int], typer.Option(help="World seed (default: synth.seed).")] = None,
    workers: Annotated[Optional[int], typer.Option(help="Worker processes (default: synth.workers).")] = None,
    timings: Annotated[
        Optional[Path],
        typer.Option(
            help="Write render timings here (JSON); kept out of " "OUT so the tree is byte-identical across runs."
        ),
    ] = None,
    preview: Annotated[
        bool,
        typer.Option(
            help="Also write OUT/preview.png: a contact sheet of day / night / "
            "rain images and depth, read back from the written files."
        ),
    ] = False,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Render day, night and rain sequences of a procedural street with exact depth and poses, written in
    the real Oxford RobotCar and nuScenes (v1.0-trainval) on-disk formats. The same seed gives
    byte-identical files."""
    from pipeline.synthetic.generate import generate
    from pipeline.synthetic.preview import write_preview

    cfg = load(params, set_).synth
    try:
        summary = generate(cfg, out, profile, seed, workers)
    except ValueError as e:
        fail(str(e))
    rc = summary["robotcar"]
    timing = summary["timing"]
    typer.echo(f"wrote {out} (profile {summary['profile']}, seed {summary['seed']}) in {timing['seconds_total']} s")
    for name, run in rc.items():
        typer.echo(
            f"  robotcar {name} [{run['condition']}]: {run['frames']} frames in "
            f"{len(run['frames_per_chunk'])} chunks, {run['lidar_scans']} lms_front scans"
        )
    for key, d in sorted(summary["nuscenes"]["scenes"].items()):
        typer.echo(
            f"  nuscenes {key}: {d['scenes']} scenes, {d['keyframes']} keyframes, "
            f"{d['camera_frames']} CAM_FRONT images"
        )
    typer.echo("  seconds per task (one worker): " + json.dumps(timing["seconds_per_task_one_worker"]))
    if preview:
        path = write_preview(out)
        typer.echo(f"preview: {path}")
    write_metrics(timings, timing | {"profile": summary["profile"]})


def synth_check(
    root: Annotated[Path, typer.Option(help="A tree written by `promptmono synth`.")],
    out: Annotated[Path, typer.Option(help="JSON file for the figures (a DVC metric).")],
    frames: Annotated[int, typer.Option(help="Frame pairs per sequence to measure.")] = 6,
    workers: Annotated[Optional[int], typer.Option(help="Worker processes (default: synth.workers); the figures "
                                                        "do not depend on it.")] = None,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Measure the synthetic world against its own ground truth: warping consistency per condition,
    the RobotCar reader's recovery of the rendered image, the official nuScenes devkit's
    lidar-to-camera projection against the ground-truth depth, and how hard the world is (`realism`:
    paired renders of realism.check_frames frames, the GT depth spread and the mean-depth prior). The
    world is rebuilt from the params recorded in ROOT/synthetic_summary.json (those that wrote the
    tree); only the realism section and synth.workers of --params are read."""
    from pipeline.synthetic.checks import run_checks

    cfg = load(params, set_)
    _require_tree(root)
    report = run_checks(root, frames, cfg.realism, cfg.synth.workers if workers is None else workers)
    write_metrics(out, report)
    typer.echo(json.dumps(report, indent=2, sort_keys=True))


def _require_tree(root: Path) -> None:
    if not (root / "robotcar").is_dir() or not (root / "nuscenes").is_dir():
        fail(f"{root}: expected robotcar/ and nuscenes/ written by `promptmono synth --out {root}`")


def synth_paired(
    root: Annotated[Path, typer.Option(help="A tree written by `promptmono synth`.")],
    out: Annotated[Path, typer.Option(help="Output: OUT/DATASET/CONDITION/ images, OUT/DATASET/paired.json.")],
    workers: Annotated[Optional[int], typer.Option(help="Worker processes (default: synth.workers); the images "
                                                        "do not depend on it.")] = None,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Render realism.score_frames day TEST frames of each dataset under every condition of that dataset (same
    geometry, pose and traffic), processed exactly as `promptmono extract` processes raw frames (the
    extract.robotcar setting's crop and size, extract.nuscenes.size), for the translation score (`gan
    score`). The world is rebuilt from ROOT/synthetic_summary.json."""
    from pipeline.config import SynthConfig, build
    from pipeline.synthetic import paired, paired_writer
    from pipeline.synthetic.generate import SUMMARY_FILE, make_plans

    cfg = load(params, set_)
    _require_tree(root)
    summary = json.loads((root / SUMMARY_FILE).read_text())
    plans = make_plans(build(SynthConfig, summary["params"], "synth"), summary["profile"], summary["seed"])
    n = cfg.realism.score_frames
    refs = {"robotcar": paired.robotcar_score_frames(plans, n), "nuscenes": paired.nuscenes_score_frames(plans, n)}
    rc = cfg.extract.robotcar
    source = {"profile": summary["profile"], "seed": summary["seed"]}
    written = paired_writer.write_paired(plans, refs, root, rc.settings[rc.setting], tuple(cfg.extract.nuscenes.size),
                                         out, source, cfg.synth.workers if workers is None else workers)
    typer.echo(json.dumps(written, indent=2, sort_keys=True))
