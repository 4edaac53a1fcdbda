"""`promptmono export`: a depth model as ONNX (image in [0, 1] -> scale-0 sigmoid disparity)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import fail


def export(
    checkpoint: Annotated[
        Path, typer.Option(help="model.pt of `promptmono train`, or a Monodepth2 folder (encoder.pth, depth.pth).")
    ],
    onnx: Annotated[Path, typer.Option("--onnx", help="ONNX file to write.")],
    check: Annotated[
        bool, typer.Option(help="Run the ONNX file with onnxruntime on random images and compare it with torch.")
    ] = True,
    opset: Annotated[Optional[int], typer.Option(help="ONNX opset (default 18; below 18: --exporter legacy).")] = None,
    exporter: Annotated[
        str, typer.Option(help="dynamo (torch.export-based, default) | legacy (deprecated TorchScript exporter).")
    ] = "dynamo",
) -> None:
    """Export a depth model to ONNX for deployment.

    Input `image`: RGB float32 (B, 3, H, W) in [0, 1] at the model's size (dynamic batch B; resize with
    INTER_AREA). Output `disparity`: the scale-0 sigmoid disparity (B, 1, H, W); depth is
    `1 / (1/max_depth + (1/min_depth - 1/max_depth) * disparity)`. The size, min/max depth, prompt module
    and whether the depth is metric are stored in the file's metadata_props. With --check (default) the
    file is run with onnxruntime on a batch of 2 random images and the max abs difference to torch printed;
    above 1e-4 the file is removed and the command fails. Needs `pip install -e '.[onnx]'`."""
    from pipeline.config import ConfigError
    from pipeline.evaluation import export as onnx_export
    from pipeline.evaluation.inference import load_depth_model
    from pipeline.models.checkpoint import CheckpointError

    try:
        onnx_export.require_onnx()
        net, meta = load_depth_model(checkpoint)
        opset = onnx_export.DEFAULT_OPSET if opset is None else opset
        metadata = onnx_export.export_onnx(net, meta, onnx, opset=opset, exporter=exporter)
        summary = {"onnx": str(onnx), "opset": opset, "exporter": exporter,
                   **{k: metadata[k] for k in ("width", "height", "prompt_module", "scale")}}
        if check:
            diff = onnx_export.check_onnx_parity(net, onnx, batch=onnx_export.EXAMPLE_BATCH, seed=0)
            summary["max_abs_diff"] = diff
            if diff > onnx_export.PARITY_TOLERANCE:
                onnx.unlink(missing_ok=True)
                fail(f"{onnx}: onnxruntime differs from torch by {diff:.3g} > {onnx_export.PARITY_TOLERANCE:g} "
                     "(file removed; --no-check keeps an unchecked export)")
    except (ConfigError, CheckpointError, onnx_export.ExportError) as e:
        fail(str(e))
    typer.echo(json.dumps(summary, sort_keys=True))
