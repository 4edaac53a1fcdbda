"""`promptmono predict`: depth maps of image files, folders and videos with a trained model."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import AutoDeviceOption, fail, stage_defaults_or_fail


def predict(
    paths: Annotated[
        list[Path], typer.Argument(help="Image files (.png .jpg .jpeg .bmp), folders, video files (.mp4 .avi "
                                        ".mov .mkv).", show_default=False)
    ],
    checkpoint: Annotated[
        Optional[Path], typer.Option(help="model.pt of `promptmono train` (or its folder), or a Monodepth2 folder "
                                          "(encoder.pth, depth.pth).")
    ] = None,
    dataset: Annotated[
        Optional[str], typer.Option(help="In the repository root, without --checkpoint: the model dvc.yaml's stage "
                                         "evaluate@DATASET scores (robotcar | nuscenes).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Output folder for `<name>_depth.png` (and `.npy`).")] = Path("predictions"),
    npy: Annotated[
        str, typer.Option(help="Also save float32 depth as `<name>_depth.npy`: none | relative | metric (metric: "
                               "only for a model trained with GT poses or velocity supervision).")
    ] = "none",
    batch_size: Annotated[int, typer.Option(min=1, help="Frames per forward pass.")] = 4,
    every_nth: Annotated[int, typer.Option(min=1, help="Videos: predict every k-th frame (1: all).")] = 1,
    recursive: Annotated[bool, typer.Option(help="Also collect the subfolders of folder arguments.")] = False,
    device: AutoDeviceOption = "auto",
) -> None:
    """Predict depth for images, folders of images / videos and video files with a PromptMono model.pt or
    Monodepth2 weights.

    Each frame is resized (INTER_AREA) to the model's input size; the predicted disparity is mapped to depth
    with the model's min/max depth and resized back (bilinear on disparity) to the frame's own size. Outputs
    in --out: `<stem>_depth.png` (disparity colour-mapped with magma, near = bright) for an image,
    `<video stem>_<frame index, 6 digits>_depth.png` for a video frame; with --recursive the subfolders
    are kept. `--npy relative` adds `_depth.npy`, float32 depth (H, W) in the model's units: a
    self-supervised model is scale-ambiguous, so scale it (e.g. median ratio to ground truth) before
    reading metres. `--npy metric` writes the same, but refuses a model whose scale is not metric.
    Inputs that would write the same output name are refused."""
    if checkpoint is None:
        if dataset is None:
            fail("missing option --checkpoint (or, in the repository root, --dataset: the model of dvc.yaml's "
                 "stage evaluate@DATASET)")
        checkpoint = stage_defaults_or_fail("evaluate", dataset, {"--model": None}, required=("--model",))["--model"]
    from pipeline.config import ConfigError
    from pipeline.data.errors import DataError
    from pipeline.evaluation.inference import load_depth_model
    from pipeline.evaluation.predict_files import collect_inputs, predict_paths
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.utils.device import DeviceError, resolve_device

    try:
        torch_device = resolve_device(device)
        sources = collect_inputs(paths, recursive=recursive, every_nth=every_nth)
        net, meta = load_depth_model(checkpoint)
        written = predict_paths(net, meta, sources, out, save_npy=npy, batch_size=batch_size, device=torch_device,
                                progress=True)
    except (ConfigError, DataError, CheckpointError, DeviceError) as e:
        fail(str(e))
    pngs = sum(1 for p in written if p.suffix == ".png")
    typer.echo(json.dumps({"depth_maps": pngs, "files": len(written), "out": str(out), "inputs": len(sources)},
                          sort_keys=True))
