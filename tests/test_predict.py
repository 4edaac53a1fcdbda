"""`promptmono predict` / `promptmono export`: depth maps of images, folders and videos; ONNX export + parity."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import typer
from typer.testing import CliRunner

from pipeline.config import LossConfig, ModelConfig, PoseConfig, TrainConfig, to_dict
from pipeline.data.errors import DataError
from pipeline.evaluation.inference import load_depth_model
from pipeline.evaluation.predict_files import collect_inputs, is_metric, predict_paths
from pipeline.models.checkpoint import MODEL_FORMAT
from pipeline.models.depth_net import DepthNet
from stages import export as export_stage
from stages import predict as predict_stage

# The network size: height >= 64, the decoder's reflection padding fails on a 1-row deepest feature.
SIZE = (128, 64)
# (W, H) of the synthetic images, all unlike the network size and unlike each other
IMAGE_SIZES = {"a.png": (96, 72), "b.jpg": (200, 100), "c.bmp": (64, 64)}
VIDEO_SIZE = (80, 60)
VIDEO_FRAMES = 7
VIDEO_FPS = 10
TOLERANCE = 1e-4


def _app() -> typer.Typer:
    """A local app with the two commands (the lead registers them in stages/cli.py)."""
    app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False)
    app.command("predict")(predict_stage.predict)
    app.command("export")(export_stage.export)
    return app


def _net(**model) -> DepthNet:
    # init_depth_m=None: a head whose output varies across pixels and images (the default initialisation
    # makes the untrained output ~constant, which would make a parity check near-vacuous)
    torch.manual_seed(0)
    return DepthNet(ModelConfig(init_depth_m=None, **model)).eval()


def _write_model(path: Path, pose: PoseConfig | None = None, **model) -> Path:
    cfg = ModelConfig(init_depth_m=None, **model)
    torch.manual_seed(0)
    net = DepthNet(cfg)
    torch.save({
        "format": MODEL_FORMAT, "dataset": "robotcar", "size": list(SIZE), "depth": net.state_dict(), "pose": None,
        "params": {"model": to_dict(cfg), "pose": to_dict(pose or PoseConfig()), "loss": to_dict(LossConfig()),
                   "train": to_dict(TrainConfig())},
        "steps": 0,
    }, path)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("predict")
    rng = np.random.default_rng(0)
    images = root / "images"
    images.mkdir()
    for name, (w, h) in IMAGE_SIZES.items():
        assert cv2.imwrite(str(images / name), rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
    (images / "notes.txt").write_text("not an image")
    (images / "sub").mkdir()
    assert cv2.imwrite(str(images / "sub" / "a.png"), rng.integers(0, 256, (40, 50, 3), dtype=np.uint8))
    video = root / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), VIDEO_FPS, VIDEO_SIZE)
    assert writer.isOpened()
    for _ in range(VIDEO_FRAMES):
        writer.write(rng.integers(0, 256, (VIDEO_SIZE[1], VIDEO_SIZE[0], 3), dtype=np.uint8))
    writer.release()
    return {
        "root": root, "images": images, "video": video,
        "model": _write_model(root / "model.pt"),
        "metric_model": _write_model(root / "metric.pt", pose=PoseConfig(source="gt")),
    }


# --------------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------------


def test_collect_inputs_sorted_folder_recursion_and_video(files):
    flat = collect_inputs([files["images"]])
    assert [s.name for s in flat] == ["a", "b", "c"]
    deep = collect_inputs([files["images"], files["images"] / "a.png"], recursive=True)
    assert [s.name for s in deep] == ["a", "b", "c", "sub/a"]  # a.png named twice is kept once
    [video] = collect_inputs([files["video"]], every_nth=3)
    assert (video.kind, video.name, video.every_nth) == ("video", "clip", 3)


def test_collect_inputs_refuses_bad_paths(files, tmp_path):
    with pytest.raises(DataError, match="no such path"):
        collect_inputs([tmp_path / "missing.png"])
    with pytest.raises(DataError, match=r"\.txt"):
        collect_inputs([files["images"] / "notes.txt"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="got none"):
        collect_inputs([tmp_path / "empty"])
    with pytest.raises(DataError, match="every_nth"):
        collect_inputs([files["video"]], every_nth=0)


def test_name_collisions_are_refused(files, tmp_path):
    (tmp_path / "other").mkdir()
    assert cv2.imwrite(str(tmp_path / "other" / "a.jpg"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(DataError, match="same output name 'a'"):
        collect_inputs([files["images"], tmp_path / "other"])
    assert cv2.imwrite(str(tmp_path / "clip_000003.png"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(DataError, match="frame name of video"):
        collect_inputs([files["video"], tmp_path / "clip_000003.png"])


# --------------------------------------------------------------------------------------------------
# Prediction
# --------------------------------------------------------------------------------------------------


def test_predict_images_and_video_frames(files, tmp_path):
    net, meta = load_depth_model(files["model"])
    sources = collect_inputs([files["images"], files["video"]], every_nth=3)
    written = predict_paths(net, meta, sources, tmp_path / "out", save_npy="relative", batch_size=3, progress=False)
    frames = {f"clip_{i:06d}": VIDEO_SIZE for i in range(0, VIDEO_FRAMES, 3)}
    expected = {Path(n).stem: s for n, s in IMAGE_SIZES.items()} | frames
    assert sorted(p.name for p in written) == sorted(f"{n}_depth{ext}" for n in expected for ext in (".png", ".npy"))
    for name, (w, h) in expected.items():
        png = cv2.imread(str(tmp_path / "out" / f"{name}_depth.png"), cv2.IMREAD_UNCHANGED)
        assert png.shape == (h, w, 3) and png.dtype == np.uint8
        depth = np.load(tmp_path / "out" / f"{name}_depth.npy")
        assert depth.shape == (h, w) and depth.dtype == np.float32
        assert np.isfinite(depth).all() and depth.min() >= meta["min_depth"] and depth.max() <= meta["max_depth"]
        assert depth.std() > 0


def test_metric_npy_needs_a_metric_model(files, tmp_path):
    net, meta = load_depth_model(files["model"])
    assert not is_metric(meta)
    sources = collect_inputs([files["images"] / "a.png"])
    with pytest.raises(DataError, match="scale-ambiguous.*relative"):
        predict_paths(net, meta, sources, tmp_path, save_npy="metric", progress=False)
    assert not list(tmp_path.iterdir())
    metric_net, metric_meta = load_depth_model(files["metric_model"])
    assert is_metric(metric_meta)
    assert is_metric({**meta, "velocity_weight": 0.5})
    written = predict_paths(metric_net, metric_meta, sources, tmp_path, save_npy="metric", progress=False)
    assert [p.name for p in written] == ["a_depth.png", "a_depth.npy"]


def test_predict_cli(files, tmp_path):
    out = tmp_path / "cli"
    result = CliRunner().invoke(_app(), [
        "predict", str(files["images"]), str(files["video"]), "--checkpoint", str(files["model"]), "--out", str(out),
        "--npy", "relative", "--every-nth", "2", "--recursive", "--device", "cpu", "--batch-size", "8",
    ])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["depth_maps"] == len(IMAGE_SIZES) + 1 + len(range(0, VIDEO_FRAMES, 2))
    assert (out / "sub" / "a_depth.png").is_file() and (out / "clip_000006_depth.npy").is_file()
    result = CliRunner().invoke(_app(), ["predict", str(files["images"]), "--checkpoint", str(files["model"]),
                                         "--out", str(out), "--npy", "metric"])
    assert result.exit_code == 1 and "scale-ambiguous" in result.output and "Traceback" not in result.output
    if not torch.cuda.is_available():
        result = CliRunner().invoke(_app(), ["predict", str(files["images"]), "--checkpoint", str(files["model"]),
                                             "--out", str(out), "--device", "cuda"])
        assert result.exit_code == 1 and "CUDA is not available" in result.output
    result = CliRunner().invoke(_app(), ["predict", "--help"])
    assert result.exit_code == 0 and "_depth.png" in result.output


# --------------------------------------------------------------------------------------------------
# ONNX export (the onnx extra; `make install` installs it, so CI runs these)
# --------------------------------------------------------------------------------------------------


def test_export_cli_gcpa_parity_metadata_and_dynamic_batch(files, tmp_path):
    pytest.importorskip("onnxruntime")
    from pipeline.evaluation.export import check_onnx_parity, read_onnx_metadata

    path = tmp_path / "gcpa.onnx"
    result = CliRunner().invoke(_app(), ["export", "--checkpoint", str(files["model"]), "--onnx", str(path)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    print(f"gcpa (dynamo, batch 2): max abs diff {summary['max_abs_diff']:.3g}")
    assert summary["max_abs_diff"] <= TOLERANCE
    metadata = read_onnx_metadata(path)
    assert (metadata["width"], metadata["height"], metadata["prompt_module"]) == ("128", "64", "gcpa")
    assert (float(metadata["min_depth"]), float(metadata["max_depth"]), metadata["scale"]) == (0.1, 100.0, "relative")
    net, _ = load_depth_model(files["model"])
    diff = check_onnx_parity(net, path, batch=1, seed=1)  # traced with batch 2: the batch is dynamic
    print(f"gcpa (dynamo, batch 1): max abs diff {diff:.3g}")
    assert diff <= TOLERANCE


@pytest.mark.parametrize("model", [{"gcpa": False}, {"prompt": "pgm_pim"}], ids=["baseline", "pgm_pim"])
def test_export_parity_baseline_and_pgm_pim(model, tmp_path):
    pytest.importorskip("onnxruntime")
    from pipeline.evaluation.export import check_onnx_parity, export_onnx

    net = _net(**model)
    meta = {"size": list(SIZE), "min_depth": 0.1, "max_depth": 100.0, "kind": "promptmono",
            "prompt_module": ModelConfig(**model).prompt_module, "backbone": "ResNet18"}
    path = tmp_path / "model.onnx"
    metadata = export_onnx(net, meta, path)
    assert metadata["prompt_module"] == str(meta["prompt_module"] or "none")
    diff = check_onnx_parity(net, path, batch=3, seed=0)  # traced with batch 2: the batch is dynamic
    print(f"{model} (dynamo, batch 3): max abs diff {diff:.3g}")
    assert diff <= TOLERANCE


def test_legacy_exporter_and_opset_limits(files, tmp_path):
    pytest.importorskip("onnxruntime")
    from pipeline.evaluation.export import ExportError, check_onnx_parity, export_onnx

    net, meta = load_depth_model(files["model"])
    with pytest.raises(ExportError, match="legacy"):
        export_onnx(net, meta, tmp_path / "m.onnx", opset=17, exporter="dynamo")
    export_onnx(net, meta, tmp_path / "m.onnx", opset=17, exporter="legacy")
    diff = check_onnx_parity(net, tmp_path / "m.onnx", batch=1)
    print(f"gcpa (legacy, opset 17, batch 1): max abs diff {diff:.3g}")
    assert diff <= TOLERANCE


def test_export_without_onnx_names_the_extra(files, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # `import onnxruntime` now raises ImportError
    result = CliRunner().invoke(_app(), ["export", "--checkpoint", str(files["model"]), "--onnx",
                                         str(tmp_path / "m.onnx")])
    assert result.exit_code == 1 and "pip install -e '.[onnx]'" in result.output
    assert not (tmp_path / "m.onnx").exists()


# --------------------------------------------------------------------------------------------------
# Known answers
# --------------------------------------------------------------------------------------------------


def test_the_cli_npy_is_the_networks_depth_computed_directly(files, tmp_path):
    """The .npy equals the depth computed here from the network and the image file (cv2 reads BGR; the
    checkpoints expect RGB in [0, 1], INTER_AREA to the network size, the scaled disparity resized
    bilinearly to the image size, depth = 1 / it)."""
    out = tmp_path / "cli"
    result = CliRunner().invoke(_app(), ["predict", str(files["images"] / "b.jpg"), "--checkpoint",
                                         str(files["model"]), "--out", str(out), "--npy", "relative"])
    assert result.exit_code == 0, result.output
    got = np.load(out / "b_depth.npy")
    state = torch.load(files["model"], weights_only=True)
    cfg = ModelConfig(init_depth_m=None)
    net = DepthNet(cfg).eval()
    net.load_state_dict(state["depth"])
    bgr = cv2.imread(str(files["images"] / "b.jpg"))
    rgb = cv2.resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), SIZE, interpolation=cv2.INTER_AREA)
    x = torch.from_numpy(rgb.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    with torch.no_grad():
        sigmoid = net(x)[0][0, 0].double().numpy()
    scaled = 1 / cfg.max_depth + (1 / cfg.min_depth - 1 / cfg.max_depth) * sigmoid
    h, w = bgr.shape[:2]
    expected = 1.0 / cv2.resize(scaled.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    assert got.shape == expected.shape
    np.testing.assert_allclose(got, expected, rtol=1e-4)
    # the same image with its channels swapped gives another depth: the check above can tell the order
    swapped = torch.from_numpy(rgb[..., ::-1].astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    with torch.no_grad():
        assert not np.allclose(net(swapped)[0][0, 0].numpy(), sigmoid, rtol=1e-3)


def test_a_pure_red_file_reaches_the_network_as_red(files, tmp_path):
    red = np.zeros((64, 128, 3), np.uint8)
    red[..., 2] = 255  # BGR on disk: pure red
    assert cv2.imwrite(str(tmp_path / "red.png"), red)
    net, meta = load_depth_model(files["model"])
    seen = []
    net.register_forward_pre_hook(lambda _module, args: seen.append(args[0].detach().clone()))
    predict_paths(net, meta, collect_inputs([tmp_path / "red.png"]), tmp_path / "out", progress=False)
    (x,) = seen
    assert x.shape == (1, 3, SIZE[1], SIZE[0])
    assert torch.allclose(x[0, 0], torch.ones(()), atol=1e-6)  # R first, in [0, 1]
    assert torch.allclose(x[0, 1:], torch.zeros(()), atol=1e-6)
