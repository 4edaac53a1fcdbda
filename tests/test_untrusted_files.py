"""Every loader of a weights file refuses a pickle that carries code, and the code never runs.

The payload writes a marker file when unpickled. It is first shown to be live (``torch.load`` with
``weights_only=False`` runs it), then handed to every entry point that reads weights: the library loaders
(``load_checkpoint``, ``read_model``, training checkpoints, evaluation / prediction models, Monodepth2
folders, CycleGAN generators, ImageNet ResNet weights, a CycleGAN training state) and the CLIs (``evaluate
--model``, ``predict --checkpoint``, ``gan translate --checkpoint``, ``train`` with a poisoned ``last.pt``
and with ``model.pretrained``). Each must refuse with a one-line error that says the file is untrusted,
and the marker must not exist afterwards.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from pipeline.models.checkpoint import CheckpointError

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"echo ran > {self.marker}",))


def _poison(path: Path, marker: Path, base: dict | None = None) -> Path:
    """``base`` (a real state dict, so only the payload can be refused) plus one entry that runs code."""
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({**(base or {"w": torch.zeros(2)}), "payload": _Payload(marker)}, path)
    return path


@pytest.fixture
def marker(tmp_path) -> Path:
    return tmp_path / "marker"


def test_the_payload_is_live(tmp_path, marker):
    path = _poison(tmp_path / "evil.pt", marker)
    torch.load(path, weights_only=False)
    assert marker.read_text().strip() == "ran"


def _depth_model_state():
    from pipeline.config import ModelConfig, to_dict
    from pipeline.models.checkpoint import MODEL_FORMAT
    from pipeline.models.depth_net import DepthNet

    cfg = ModelConfig(gcpa=False)
    return {"format": MODEL_FORMAT, "dataset": "robotcar", "size": [128, 64], "depth": DepthNet(cfg).state_dict(),
            "pose": None, "params": {"model": to_dict(cfg), "pose": {"source": "gt"}}, "steps": 0}


def _loaders(tmp_path: Path, marker: Path):
    from pipeline.evaluation.inference import load_depth_model
    from pipeline.models.checkpoint import load_checkpoint, read_model
    from pipeline.models.cyclegan import load_generator
    from pipeline.models.encoder import ResnetEncoder
    from pipeline.train.state import read_checkpoint

    model = _poison(tmp_path / "model.pt", marker, _depth_model_state())
    md2 = tmp_path / "md2"
    _poison(md2 / "encoder.pth", marker, {"height": 64, "width": 128})
    _poison(md2 / "depth.pth", marker)
    return {
        "load_checkpoint": lambda: load_checkpoint(model),
        "read_model": lambda: read_model(model),
        "training checkpoint (read_checkpoint)": lambda: read_checkpoint(model, "fingerprint"),
        "evaluation / prediction model (load_depth_model)": lambda: load_depth_model(model),
        "Monodepth2 folder": lambda: load_depth_model(md2),
        "CycleGAN generator": lambda: load_generator(_poison(tmp_path / "G.pth", marker)),
        "ImageNet ResNet weights": lambda: ResnetEncoder(18, pretrained=str(_poison(tmp_path / "r18.pth", marker))),
    }


@pytest.mark.parametrize("entry", ["load_checkpoint", "read_model", "training checkpoint (read_checkpoint)",
                                   "evaluation / prediction model (load_depth_model)", "Monodepth2 folder",
                                   "CycleGAN generator", "ImageNet ResNet weights"])
def test_library_loaders_refuse_code(tmp_path, marker, entry):
    load = _loaders(tmp_path, marker)[entry]
    with pytest.raises(CheckpointError, match="untrusted"):
        load()
    assert not marker.exists()


def test_a_poisoned_cyclegan_training_state_is_refused(tmp_path, marker):
    import cv2

    from pipeline.config import GanProfile
    from pipeline.translation.domains import Domains
    from pipeline.translation.train import STATE_FILE, run_train, work_folder

    images = tmp_path / "images"
    images.mkdir()
    rng = np.random.default_rng(0)
    paths = []
    for i in range(2):
        p = images / f"{i}.png"
        cv2.imwrite(str(p), rng.integers(0, 256, (64, 96, 3), dtype=np.uint8))
        paths.append(p)
    dom = Domains(a_train=paths[:1], b_train=paths[1:], a_test=paths[:1], b_test=paths[1:])
    out = tmp_path / "gan"
    _poison(work_folder(out) / STATE_FILE, marker)  # where a killed run leaves its state
    prof = GanProfile(ngf=8, n_blocks=1, ndf=8, n_epochs=1, n_epochs_decay=0, iterations_per_epoch=1,
                      preprocess="crop", crop_size=32, load_size=32)
    with pytest.raises(CheckpointError, match="untrusted"):
        run_train(prof, dom, out, seed=0, target="night", meta={}, resume=True, device="cpu")
    assert not marker.exists()


def _app():
    from stages.cli import app

    return app


def _no_traceback_refusal(result) -> None:
    assert result.exit_code == 1, result.output
    assert "untrusted" in result.output and "Traceback" not in result.output


def test_clis_refuse_code(tmp_path, marker, tiny_robotcar):
    runner = CliRunner()
    model = _poison(tmp_path / "model.pt", marker, _depth_model_state())
    frames = tiny_robotcar["frames"]
    evaluate = runner.invoke(_app(), [
        "evaluate", "--dataset", "robotcar", "--frames", str(frames), "--model", str(model), "--metrics",
        str(tmp_path / "m.json"), "--report", str(tmp_path / "r.md"), "--qualitative", str(tmp_path / "q.png"),
        "--bins-csv", str(tmp_path / "b.csv"), "--params", str(PARAMS)])
    _no_traceback_refusal(evaluate)
    image = next((frames / "images").rglob("*.png"))
    predict = runner.invoke(_app(), ["predict", str(image), "--checkpoint", str(model), "--out", str(tmp_path / "p")])
    _no_traceback_refusal(predict)
    translate = runner.invoke(_app(), ["gan", "translate", "--checkpoint", str(_poison(tmp_path / "G.pth", marker)),
                                       "--input", str(image.parent), "--output", str(tmp_path / "t"), "--params",
                                       str(PARAMS)])
    _no_traceback_refusal(translate)
    assert not marker.exists()


@pytest.mark.slow
def test_training_refuses_a_poisoned_checkpoint_and_pretrained_weights(tmp_path, marker, tiny_robotcar):
    from tests.conftest import TINY_TRAIN  # the tiny training overrides

    runner = CliRunner()
    base = ["train", "--dataset", "robotcar", "--frames", str(tiny_robotcar["frames"]), "--pairs",
            str(tiny_robotcar["pairs"]), "--out", str(tmp_path / "out"), "--device", "cpu", "--params", str(PARAMS),
            *TINY_TRAIN]
    ckpt = tmp_path / "ckpt"
    _poison(ckpt / "last.pt", marker)
    _no_traceback_refusal(runner.invoke(_app(), [*base, "--checkpoints", str(ckpt)]))
    shutil.rmtree(ckpt)
    weights = _poison(tmp_path / "resnet18.pth", marker)
    result = runner.invoke(_app(), [*base, "--checkpoints", str(ckpt), "--set", f"model.pretrained={weights}"])
    _no_traceback_refusal(result)
    assert not marker.exists()
