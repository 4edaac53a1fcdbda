"""ONNX export of a depth model (``promptmono export``) and its onnxruntime parity check.

The exported graph (:class:`DisparityOutput`) takes ``image``, an RGB float32 tensor (B, 3, H, W) in [0, 1]
at the model's input size (``meta["size"]`` = [W, H]; resize with INTER_AREA as ``promptmono predict`` does),
with a dynamic batch B, and returns ``disparity``, the scale-0 **sigmoid** disparity (B, 1, H, W) in (0, 1).
Depth is ``1 / (1/max_depth + (1/min_depth - 1/max_depth) * disparity)`` (Monodepth2's ``disp_to_depth``);
min/max depth, the size, the prompt module and whether the depth is metric are stored in the model's
``metadata_props`` (:func:`onnx_metadata`). A scale-ambiguous model's depth needs scaling (median ratio).

Exporter: the torch.export-based one (``torch.onnx.export(..., dynamo=True)``, the default since torch 2.9,
needs onnxscript) is used by default; on torch 2.13 it exports the baseline, GCPA (3-D convs, prompts
resized to the static feature size, L2-normalised attention) and PGM+PIM models at opset 18 with onnxruntime
agreeing to ~1e-7. Its version converter cannot go below opset 18 (no ``Pad`` adapter), so an older opset
needs ``exporter="legacy"`` (the deprecated TorchScript exporter, ``dynamo=False``), which exports the same
models as well. torch.export specialises dimensions of size 0 or 1, so the dynamic batch is traced with an
example batch of :data:`EXAMPLE_BATCH`.

Needs the ``onnx`` extra (``pip install -e '.[onnx]'``: onnx, onnxscript, onnxruntime); :func:`require_onnx`.
The model is serialised in one file (weights inline; fine below protobuf's 2 GiB, ResNet-50 is ~0.1 GiB).
"""

from __future__ import annotations

import contextlib
import copy
import io
import logging
import warnings
from pathlib import Path
from typing import Literal, Optional

import numpy as np
import torch
from torch import nn

from pipeline.evaluation.predict_files import is_metric
from pipeline.utils.atomic import atomic_write_bytes

ONNX_FORMAT = "promptmono-disparity-onnx/1"
INSTALL_HINT = "pip install -e '.[onnx]'"
EXPORTERS = ("dynamo", "legacy")
DEFAULT_OPSET = 18
#: the lowest opset the dynamo exporter produces here (it emits 18; its converter has no Pad adapter below)
DYNAMO_MIN_OPSET = 18
INPUT_NAME = "image"
OUTPUT_NAME = "disparity"
BATCH_DIM = "batch"
#: torch.export specialises size-0/1 dimensions: trace with this batch so the batch stays dynamic
EXAMPLE_BATCH = 2
#: largest acceptable |onnxruntime - torch| of the disparity (``promptmono export --check``)
PARITY_TOLERANCE = 1e-4
#: logs the (irrelevant) missing torchvision ops on every dynamo export
REGISTRATION_LOGGER = "torch.onnx._internal.exporter._registration"

Exporter = Literal["dynamo", "legacy"]


class ExportError(RuntimeError):
    """The model could not be exported (or its ONNX file could not be read back); one line."""


def require_onnx() -> None:
    """ExportError naming the install command when onnx, onnxscript or onnxruntime is missing."""
    for module in ("onnx", "onnxscript", "onnxruntime"):
        try:
            __import__(module)
        except ImportError:
            raise ExportError(f"{module} is not installed; install the ONNX extra: {INSTALL_HINT}") from None


class DisparityOutput(nn.Module):
    """The exported graph: RGB (B, 3, H, W) in [0, 1] -> scale-0 sigmoid disparity (B, 1, H, W)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.net(image)[0]


def onnx_metadata(meta: dict, exporter: str, opset: int) -> dict[str, str]:
    """The ``metadata_props`` written into the ONNX file (all values strings)."""
    w, h = (int(v) for v in meta["size"])
    return {
        "format": ONNX_FORMAT,
        "input": f"{INPUT_NAME}: RGB float32 (B, 3, {h}, {w}) in [0, 1]",
        "output": f"{OUTPUT_NAME}: scale-0 sigmoid disparity float32 (B, 1, {h}, {w}) in (0, 1)",
        "depth": "1 / (1/max_depth + (1/min_depth - 1/max_depth) * disparity)",
        "width": str(w),
        "height": str(h),
        "min_depth": repr(float(meta["min_depth"])),
        "max_depth": repr(float(meta["max_depth"])),
        "prompt_module": str(meta.get("prompt_module") or "none"),
        "backbone": str(meta.get("backbone")),
        "scale": "metric" if is_metric(meta) else "relative",
        "source_kind": str(meta.get("kind")),
        "dataset": str(meta.get("dataset")),
        "steps": str(meta.get("steps")),
        "exporter": exporter,
        "opset": str(opset),
        "torch": torch.__version__,
    }


@contextlib.contextmanager
def _quiet_exporter():
    """Silence the exporters' deprecation / tracer warnings and the dynamo exporter's torchvision notes."""
    logger = logging.getLogger(REGISTRATION_LOGGER)
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)


def _cpu_wrapper(net: nn.Module) -> DisparityOutput:
    """A float32 CPU eval-mode copy of ``net`` in the export wrapper (the caller's net is left as it was)."""
    return DisparityOutput(copy.deepcopy(net)).cpu().float().eval()


def _export_proto(wrapper: DisparityOutput, example: torch.Tensor, opset: int, exporter: Exporter):
    import onnx

    if exporter == "dynamo":
        program = torch.onnx.export(
            wrapper, (example,), None, dynamo=True, verbose=False, opset_version=opset,
            input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
            dynamic_shapes={INPUT_NAME: {0: torch.export.Dim(BATCH_DIM)}},  # keyed by forward()'s arg name
        )
        return program.model_proto
    buf = io.BytesIO()
    torch.onnx.export(
        wrapper, (example,), buf, dynamo=False, opset_version=opset, input_names=[INPUT_NAME],
        output_names=[OUTPUT_NAME], dynamic_axes={INPUT_NAME: {0: BATCH_DIM}, OUTPUT_NAME: {0: BATCH_DIM}},
    )
    return onnx.load_from_string(buf.getvalue())


def export_onnx(
    net: nn.Module, meta: dict, path: str | Path, opset: int = DEFAULT_OPSET, exporter: Exporter = "dynamo"
) -> dict[str, str]:
    """Write ``net`` (as :func:`load_depth_model` returns it, with its ``meta``) to ``path``; the metadata.

    ExportError for an unusable exporter/opset, a failed export or missing ONNX packages.
    """
    require_onnx()
    import onnx

    if exporter not in EXPORTERS:
        raise ExportError(f"exporter: expected one of {' | '.join(EXPORTERS)}, got {exporter!r}")
    if exporter == "dynamo" and opset < DYNAMO_MIN_OPSET:
        raise ExportError(f"opset {opset}: the dynamo exporter produces opset >= {DYNAMO_MIN_OPSET} only; "
                          "use the legacy exporter for an older opset")
    w, h = (int(v) for v in meta["size"])
    wrapper = _cpu_wrapper(net)
    example = torch.rand(EXAMPLE_BATCH, 3, h, w, generator=torch.Generator().manual_seed(0))
    try:
        with _quiet_exporter(), torch.no_grad():
            model = _export_proto(wrapper, example, opset, exporter)
    except Exception as e:  # the exporters raise many types; one line for the CLI
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ExportError(f"{exporter} ONNX export (opset {opset}) failed: {first}") from e
    got = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), None)
    if got != opset:
        raise ExportError(f"{exporter} ONNX export: asked for opset {opset}, the exporter wrote {got}")
    metadata = onnx_metadata(meta, exporter, opset)
    onnx.helper.set_model_props(model, metadata)
    model.doc_string = (f"PromptMono depth ({metadata['backbone']}, prompt module {metadata['prompt_module']}): "
                        f"{metadata['input']} -> {metadata['output']}; depth = {metadata['depth']}")
    onnx.checker.check_model(model)
    atomic_write_bytes(path, model.SerializeToString())
    return metadata


def read_onnx_metadata(path: str | Path) -> dict[str, str]:
    """The ``metadata_props`` of an ONNX file as a dict."""
    require_onnx()
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in model.metadata_props}


def check_onnx_parity(net: nn.Module, path: str | Path, batch: int = EXAMPLE_BATCH, seed: int = 0,
                      size: Optional[tuple[int, int]] = None) -> float:
    """Max |onnxruntime - torch| of the disparity on ``batch`` random images (uniform [0, 1), ``seed``).

    The ONNX file is run on onnxruntime's CPU provider, the torch reference on a float32 CPU copy of ``net``;
    the input size (W, H) is ``size`` or the one the file's input declares.
    """
    require_onnx()
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    declared = session.get_inputs()[0]
    if size is None:
        h, w = declared.shape[2:]
        if not isinstance(h, int) or not isinstance(w, int):
            raise ExportError(f"{path}: input {declared.name} has no static size {declared.shape}; pass size")
        size = (w, h)
    w, h = size
    images = torch.rand(batch, 3, h, w, generator=torch.Generator().manual_seed(seed))
    with torch.no_grad():
        reference = _cpu_wrapper(net)(images).numpy()
    got = session.run([OUTPUT_NAME], {declared.name: images.numpy()})[0]
    if got.shape != reference.shape:
        raise ExportError(f"{path}: onnxruntime output {got.shape}, torch {reference.shape}")
    return float(np.abs(got.astype(np.float64) - reference.astype(np.float64)).max())
