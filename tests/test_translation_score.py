"""Known answers of the translation score (pipeline/translation/score.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from pipeline.data import paired_renders
from pipeline.data.images import read_rgb
from pipeline.data.manifest import read_frames
from pipeline.models.cyclegan import ResnetGenerator
from pipeline.translation import score as sc
from pipeline.translation.stats import SetStats
from stages.cli import app
from tests.conftest import PARAMS


def _images(seed: int, n: int = 3, shape=(32, 48, 3), high: int = 200) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, high, size=shape, dtype=np.uint8) for _ in range(n)]


def test_histogram_match_to_its_own_histogram_is_the_identity():
    image = _images(0, 1)[0]
    assert np.array_equal(sc.histogram_match(image, SetStats.of([image]).hist), image)


def test_histogram_match_moves_an_image_onto_a_shifted_reference():
    image = _images(1, 1)[0]
    reference = SetStats.of([image + np.uint8(50)]).hist  # values 50..249
    assert np.array_equal(sc.histogram_match(image, reference), image + np.uint8(50))


def test_histogram_match_takes_each_channel_from_the_reference():
    image = np.zeros((10, 10, 3), np.uint8)
    image[:, 5:] = 100
    hist = np.zeros((3, 256), np.int64)
    hist[0, [20, 220]] = 1  # red: half at 20, half at 220; green, blue: everything at 7
    hist[1:, 7] = 1
    out = sc.histogram_match(image, hist)
    assert set(out[..., 0].ravel().tolist()) == {20, 220} and (out[:, 5:, 0] == 220).all()
    assert (out[..., 1:] == 7).all()


def test_frame_errors_of_known_pairs():
    a = np.full((40, 40, 3), 100, np.uint8)
    assert sc.frame_errors(a, a) == {"mae": 0.0, "ssim": pytest.approx(1.0)}
    assert sc.frame_errors(a, a + np.uint8(51))["mae"] == pytest.approx(0.2)
    noisy = _images(2, 1, (40, 40, 3), 256)[0]
    assert sc.frame_errors(noisy, _images(3, 1, (40, 40, 3), 256)[0])["ssim"] < 0.1
    with pytest.raises(ValueError, match="differ in size"):
        sc.frame_errors(a, a[:10])


def test_the_identity_translator_scores_the_identity_baseline():
    day, night = _images(4), [im // 4 for im in _images(5)]
    result = sc.score(lambda images: list(images), day, night, SetStats.of(night).hist)
    assert result["translator"] == result["identity"] and result["mae_skill"]["translator"] == 0.0
    assert result["frames"] == 3


def test_a_perfect_translator_and_the_histogram_baseline():
    day = _images(6)
    night = [im // 4 for im in day]  # a global tone curve: the histogram match recovers most of it
    result = sc.score(lambda images: [im // 4 for im in images], day, night, SetStats.of(night).hist)
    assert result["translator"] == {"mae": 0.0, "ssim": 1.0} and result["mae_skill"]["translator"] == 1.0
    assert result["mae_skill"]["histogram_match"] > 0.9
    assert result["histogram_match"]["mae"] < result["identity"]["mae"]


def test_paired_renders_of_another_tree_are_not_scored(tmp_path):
    record = {"raw_root": str(tmp_path / "synthetic" / "robotcar"), "conditions": ["day-clear", "night"]}
    assert sc.unavailable_reason(record, "night", tmp_path / "synthetic" / "robotcar") is None
    assert "real data has no paired renders" in sc.unavailable_reason(record, "night", tmp_path / "real")
    assert "no 'day-rain' frames" in sc.unavailable_reason(record, "day-rain", tmp_path / "synthetic" / "robotcar")


# --------------------------------------------------------------------------------------------------
# Stages, on the tiny synthetic world: synth-paired then gan score
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_ns_frames(tiny_nuscenes):
    """The session's tiny nuScenes extraction (default config; read-only)."""
    return tiny_nuscenes["frames"]


@pytest.fixture(scope="module")
def tiny_paired(tiny_tree, tmp_path_factory):
    out = tmp_path_factory.mktemp("score") / "paired"
    result = CliRunner().invoke(app, ["synth-paired", "--root", str(tiny_tree), "--out", str(out),
                                      "--params", str(PARAMS)])
    assert result.exit_code == 0, result.output
    return out


def test_paired_renders_do_not_depend_on_the_worker_count(tiny_paired, tiny_tree, tmp_path):
    # the fixture rendered on synth.workers (2) spawned workers; one worker writes the same bytes
    out = tmp_path / "paired"
    result = CliRunner().invoke(app, ["synth-paired", "--root", str(tiny_tree), "--out", str(out), "--workers", "1",
                                      "--params", str(PARAMS)])
    assert result.exit_code == 0, result.output
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    expected = sorted(p.relative_to(tiny_paired) for p in tiny_paired.rglob("*") if p.is_file())
    assert len(files) > 10 and files == expected
    assert all((out / f).read_bytes() == (tiny_paired / f).read_bytes() for f in files)


def _extracted_image(frames, df, condition: str, t_us: int):
    row = df[(df["timestamp_us"] == t_us) & (df["condition"] == condition) & (df["split"] == "test")]
    assert len(row) == 1, (condition, t_us)
    return read_rgb(frames / row["image"].iloc[0])


@pytest.mark.slow
def test_paired_day_renders_are_the_extracted_test_frames(tiny_paired, tiny_ns_frames, tiny_robotcar):
    """The paired day render of a day test frame, processed as extracted, IS that frame's extracted image."""
    frames = {"nuscenes": tiny_ns_frames, "robotcar": tiny_robotcar["frames"]}
    expected_conditions = {"nuscenes": ["day-clear", "day-rain", "night"], "robotcar": ["day-clear", "night"]}
    for dataset, folder in frames.items():
        df, _ = read_frames(folder / "frames.parquet")
        record = paired_renders.read_record(tiny_paired / dataset)
        assert record["conditions"] == expected_conditions[dataset] and record["frames"]
        for name in record["frames"]:
            t_us = int(name.split("_")[1])
            paired = read_rgb(paired_renders.image_path(tiny_paired / dataset, "day-clear", name, record["image_ext"]))
            assert np.array_equal(paired, _extracted_image(folder, df, "day-clear", t_us)), (dataset, name)
            night = read_rgb(paired_renders.image_path(tiny_paired / dataset, "night", name, record["image_ext"]))
            assert night.shape == paired.shape and night.mean() < paired.mean()


@pytest.mark.slow
def test_gan_score_stage_scores_both_generators_or_says_why_not(tiny_paired, tiny_ns_frames, tiny_tree, tmp_path):
    model = tmp_path / "gan"
    model.mkdir()
    torch.manual_seed(0)
    for net in ("G_A", "G_B"):
        torch.save(ResnetGenerator(ngf=4, n_blocks=1).state_dict(), model / f"latest_net_{net}.pth")
    args = ["gan", "score", "--dataset", "nuscenes", "--target", "night", "--model", str(model), "--paired",
            str(tiny_paired / "nuscenes"), "--frames", str(tiny_ns_frames), "--params", str(PARAMS)]
    synthetic = ["--set", f"extract.nuscenes.root={tiny_tree / 'nuscenes'}", "--metrics", str(tmp_path / "m.json")]
    result = CliRunner().invoke(app, args + synthetic)
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["available"] and metrics["condition"] == "night"
    frames = len(paired_renders.read_record(tiny_paired / "nuscenes")["frames"])
    for way in ("to_target", "to_day"):
        assert set(metrics[way]) == {"translator", "identity", "histogram_match", "frames", "mae_skill"}
        assert metrics[way]["frames"] == frames > 1
    assert metrics["to_target"]["identity"] == metrics["to_day"]["identity"]  # |day - night| both ways
    real = CliRunner().invoke(app, args + ["--set", "extract.nuscenes.root=/elsewhere/nuscenes", "--metrics",
                                           str(tmp_path / "r.json")])
    assert real.exit_code == 0, real.output
    absent = json.loads((tmp_path / "r.json").read_text())
    assert absent["available"] is False and "real data has no paired renders" in absent["reason"]
