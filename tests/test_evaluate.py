"""Evaluation end to end on the tiny synthetic world: CLI outputs, an oracle, baselines, Monodepth2 folders."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import typer
from typer.testing import CliRunner

from pipeline.config import ModelConfig, to_dict
from pipeline.config.evaluation import EvalConfig
from pipeline.data.depth_prior import leave_one_cluster_out
from pipeline.evaluation import clusters as evaluation_clusters
from pipeline.evaluation.evaluate import MeanDepthPrior, evaluate_predictions, run_evaluation, sample_indices
from pipeline.evaluation.inference import load_depth_model, predict_depth
from pipeline.evaluation.metrics import METRIC_NAMES, mean_metrics, scored
from pipeline.evaluation.protocols import ProtocolError, get_protocol, select_pixels
from pipeline.evaluation.testset import load_gt, read_test_set
from pipeline.models.depth_net import DepthNet
from stages.evaluate import evaluate
from tests.conftest import write_untrained_model

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"
SIZE = (128, 64)  # network input [W, H] (aspect 2 like the 512x256 frames; H = 32 leaves a 1-row deepest map)
CONDITIONS = ("day", "night")
CAPS = ("40m", "60m")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def frames(tiny_robotcar) -> Path:
    """The session's tiny RobotCar extraction (default config; read-only)."""
    return tiny_robotcar["frames"]


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    return write_untrained_model(tmp_path_factory.mktemp("model") / "model.pt", SIZE)


def _app() -> typer.Typer:
    app = typer.Typer()
    app.command("evaluate")(evaluate)
    app.command("noop")(lambda: None)  # a second command keeps `evaluate` a named subcommand
    return app


def test_cli_writes_nested_metrics_report_figure_and_csvs(frames, model_file, tmp_path):
    out = {"metrics": tmp_path / "metrics" / "robotcar.json", "report": tmp_path / "reports" / "robotcar.md",
           "qualitative": tmp_path / "reports" / "q.png", "bins-csv": tmp_path / "reports" / "bins.csv",
           "per-image": tmp_path / "reports" / "per_image.csv"}
    args = ["evaluate", "--dataset", "robotcar", "--frames", str(frames), "--model", str(model_file),
            "--device", "cpu", "--params", str(PARAMS), "--set", "eval.batch_size=4",
            # the tiny world's test frames are 0.37 m apart: 0.1 m stretches make each frame a cluster, so the
            # mean-depth baseline has other clusters to average (the default 100 m: test_the_mean_depth_...)
            "--set", "eval.cluster_stretch_m=0.1"]
    for flag, path in out.items():
        args += [f"--{flag}", str(path)]
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 0, result.output
    doc = json.loads(out["metrics"].read_text())
    for block in (doc, doc["baselines"]["flat"], doc["baselines"]["mean_depth"]):
        for condition in CONDITIONS:
            for cap in CAPS:
                assert set(block[condition][cap]) == set(METRIC_NAMES)
                assert all(isinstance(v, float) for v in block[condition][cap].values())
                assert block[condition]["counts"][cap]["images"] == 3
                # every mean has its bootstrap interval beside it, around it
                ci = block[condition]["ci"][cap]
                assert set(ci) == set(METRIC_NAMES)
                for m in METRIC_NAMES:
                    assert ci[m][0] - 1e-12 <= block[condition][cap][m] <= ci[m][1] + 1e-12
            assert block[condition]["counts"]["frames"] == 3
    assert doc["intervals"] == {"method": "percentile bootstrap over test images", "confidence": 0.95,
                                "resamples": 2000, "seed": 0}
    assert doc["model"]["kind"] == "promptmono" and doc["model"]["prompt_module"] == "gcpa"
    assert doc["model"]["steps"] == 0 and doc["model"]["size"] == list(SIZE)
    assert doc["protocol"] == "robotcar_adds" and doc["scaling"] == "median"
    estimate = doc["baselines"]["mean_depth"]["estimate"]
    assert estimate["cell_px"] == 10 and estimate["clusters"] == {"day": 3, "night": 3}
    assert estimate["cluster_unit"].startswith("stretch of 0.1 m of a run")
    report = out["report"].read_text()
    assert "mean GT depth of other stretches, 10-px cells (median-scaled)" in report
    assert "clusters per condition: Day 3, Night 3" in report
    assert "paper (real RobotCar)" in report and "ours (this run," in report and "## Night" in report
    assert out["qualitative"].read_bytes().startswith(PNG_SIGNATURE)
    bins = pd.read_csv(out["bins-csv"])
    assert list(bins.columns) == ["condition", "bin_low", "bin_high", "bin_centre", "abs_rel", "pixels"]
    assert set(bins["condition"]) == set(CONDITIONS) and (bins["pixels"] > 0).all()
    per_image = pd.read_csv(out["per-image"], dtype={"frame_id": str})
    assert len(per_image) == 6 * len(CAPS) and set(per_image["cap_m"]) == {40.0, 60.0}
    # the abs_rel interval is the bootstrap of the per-image rows, and a rerun draws the same one
    from pipeline.evaluation.bootstrap import mean_intervals
    from pipeline.utils.hashing import stable_seed

    night = per_image[(per_image["condition"] == "night") & (per_image["cap_m"] == 40.0)].to_dict("records")
    again = mean_intervals(night, METRIC_NAMES, 0.95, 2000, stable_seed(0, "depth", "night", "40m"))
    assert again["abs_rel"] == pytest.approx(doc["night"]["ci"]["40m"]["abs_rel"], rel=1e-5)
    assert "percentile-bootstrap interval" in report


def test_cli_reports_a_bad_model_in_one_line(frames, tmp_path):
    bad = tmp_path / "model.pt"
    bad.write_bytes(b"not a checkpoint")
    args = ["evaluate", "--dataset", "robotcar", "--frames", str(frames), "--model", str(bad),
            "--metrics", str(tmp_path / "m.json"), "--report", str(tmp_path / "r.md"), "--qualitative",
            str(tmp_path / "q.png"), "--bins-csv", str(tmp_path / "b.csv"), "--params", str(PARAMS)]
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 1
    assert "error:" in result.output and "model.pt" in result.output
    assert not (tmp_path / "m.json").exists()


def _clusters(frames: Path, cfg: EvalConfig | None = None) -> dict[str, str]:
    cfg = cfg or EvalConfig()
    return evaluation_clusters.read_frame_clusters(frames, cfg.cluster_stretch_m, cfg.cluster_fallback_frames)


def test_the_gt_as_prediction_is_perfect(frames):
    test_set = read_test_set(frames, "robotcar")
    oracle = {f.frame_id: load_gt(f, test_set) for f in test_set.frames}
    for scaling in ("median", "none"):
        result = evaluate_predictions(test_set, oracle.items(), EvalConfig(scaling=scaling), "robotcar_adds",
                                      clusters=_clusters(frames))
        for condition in CONDITIONS:
            for cap in CAPS:
                assert result.metrics[condition][cap]["abs_rel"] == 0.0
                assert result.metrics[condition][cap]["a1"] == 1.0
                assert result.metrics[condition]["counts"][cap]["ratio_median"] == 1.0
        assert all(r["abs_rel"] == 0.0 for r in result.bins if r["pixels"])
        assert len(result.samples) == 2 * EvalConfig().qualitative_per_condition
        # the trivial baselines are worse than the oracle but valid
        assert result.baselines["flat"]["night"]["60m"]["abs_rel"] > 0


def test_predictions_must_cover_every_frame_once(frames):
    test_set = read_test_set(frames, "robotcar")
    oracle = [(f.frame_id, load_gt(f, test_set)) for f in test_set.frames]
    clusters = _clusters(frames)
    with pytest.raises(ValueError, match="no prediction"):
        evaluate_predictions(test_set, oracle[1:], EvalConfig(), "robotcar_adds", clusters=clusters)
    with pytest.raises(ValueError, match="two predictions"):
        evaluate_predictions(test_set, oracle + oracle[:1], EvalConfig(), "robotcar_adds", clusters=clusters)
    with pytest.raises(ValueError, match="GT resolution"):
        evaluate_predictions(test_set, [(i, d[:10]) for i, d in oracle], EvalConfig(), "robotcar_adds",
                             clusters=clusters)
    with pytest.raises(ProtocolError, match="Mstar"):  # frames of setting M under the RNW/STEPS protocol
        evaluate_predictions(test_set, oracle, EvalConfig(), "robotcar_rnw", clusters=clusters)
    with pytest.raises(ValueError, match="clusters"):  # the mean-depth baseline cannot guess them
        evaluate_predictions(test_set, oracle, EvalConfig(), "robotcar_adds")
    with pytest.raises(ValueError, match="no cluster label"):
        evaluate_predictions(test_set, oracle, EvalConfig(), "robotcar_adds", clusters={oracle[0][0]: "a"})


def test_mean_depth_prior_leaves_the_cluster_out():
    a = np.array([[2.0, 0.0, 6.0]])
    b = np.array([[4.0, 0.0, 0.0]])
    c = np.array([[6.0, 3.0, 0.0]])
    prior = MeanDepthPrior((1, 3), ["night", "day"], cell_px=1)
    for cluster, gt in (("s0", a), ("s0", b), ("s1", c)):
        prior.add("night", cluster, gt)
    prior.add("day", "s2", np.full((1, 3), 50.0))  # another condition never enters night's prior
    # a and b (s0): c only; pixel 2 has no point of c, nor its 2-px block -> the 4-px block: c's pooled (6+3)/2
    assert prior.leave_out("night", "s0").ravel().tolist() == pytest.approx([6.0, 3.0, 4.5])
    # c (s1): a and b; pixel 0 = mean(2, 4); pixel 1 none -> its 2-px block (pixels 0-1): mean(2, 4); pixel 2: 6
    assert prior.leave_out("night", "s1").ravel().tolist() == pytest.approx([3.0, 3.0, 6.0])
    assert prior.clusters() == {"night": 2, "day": 1}
    assert prior.leave_out("day", "s2") is None  # one cluster: nothing else to average
    # 2-px cells: c from a and b: cell 0 (pixels 0-1) = mean(2, 4), cell 1 (pixel 2) = 6
    cells = MeanDepthPrior((1, 3), ["night"], cell_px=2)
    for cluster, gt in (("s0", a), ("s0", b), ("s1", c)):
        cells.add("night", cluster, gt)
    assert cells.leave_out("night", "s1").ravel().tolist() == pytest.approx([3.0, 3.0, 6.0])
    assert cells.leave_out("night", "s0").ravel().tolist() == pytest.approx([4.5, 4.5, 4.5])


def test_the_mean_depth_baseline_is_the_median_scaled_leave_one_cluster_out_prior(frames):
    """Through evaluate_predictions: each image's mean-depth row equals the metrics of the prior of the other
    clusters (depth_prior.leave_one_cluster_out), median-scaled, computed here; the estimate is recorded."""
    test_set = read_test_set(frames, "robotcar")
    cfg = EvalConfig(cluster_stretch_m=1e-6, prior_cell_px=4, bootstrap_resamples=10)  # a frame per stretch
    clusters = _clusters(frames, cfg)
    oracle = {f.frame_id: load_gt(f, test_set) for f in test_set.frames}
    result = evaluate_predictions(test_set, oracle.items(), cfg, "robotcar_adds", clusters=clusters)
    block = result.baselines["mean_depth"]
    protocol = get_protocol("robotcar_adds", "robotcar")
    for condition in CONDITIONS:
        frames_of = test_set.of(condition)
        assert len({clusters[f.frame_id] for f in frames_of}) == len(frames_of) == 3
        gts = [oracle[f.frame_id] for f in frames_of]
        priors = leave_one_cluster_out(gts, [clusters[f.frame_id] for f in frames_of], 4)
        for cap in CAPS:
            rows = [scored(select_pixels(g, p, protocol, float(cap[:-1]), "median")) for g, p in zip(gts, priors)]
            assert block[condition][cap]["abs_rel"] == pytest.approx(mean_metrics(rows)["abs_rel"], rel=1e-9)
            assert block[condition]["counts"][cap]["images"] == 3
    assert block["estimate"]["cell_px"] == 4 and block["estimate"]["clusters"] == {"day": 3, "night": 3}
    assert block["estimate"]["cluster_unit"].startswith("stretch of 1e-06 m of a run")
    # default 100 m stretches: the tiny world's 3 test frames of a condition lie in one stretch, so no other
    # cluster is left to average and the baseline scores no image there
    one = evaluate_predictions(test_set, oracle.items(), EvalConfig(bootstrap_resamples=10), "robotcar_adds",
                               clusters=_clusters(frames))
    estimate = one.baselines["mean_depth"]["estimate"]
    for condition, n in estimate["clusters"].items():
        if n == 1:
            assert one.baselines["mean_depth"][condition]["60m"]["abs_rel"] is None
            assert one.baselines["mean_depth"][condition]["counts"]["60m"]["images"] == 0


def _frames_table(rows: list[tuple]) -> pd.DataFrame:
    """A frames table of (dataset, sequence, frame_id, timestamp_s, x_m or None, split, role) rows."""
    def pose(x):
        return None if x is None else [1.0, 0, 0, x, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0]

    return pd.DataFrame([{"dataset": d, "sequence": s, "condition": "day-clear", "frame_id": f,
                          "timestamp_us": int(t * 1e6), "T_world_cam": pose(x), "split": sp, "role": r}
                         for d, s, f, t, x, sp, r in rows])


def test_stretches_cut_a_run_by_travelled_distance_time_gaps_and_missing_poses():
    stretch = evaluation_clusters.stretch_indices
    t = [float(i) for i in range(9)]
    steps_30m = [np.array([30.0 * i, 0.0, 0.0]) for i in range(9)]
    # 0..90 m travelled < 100 m: one stretch; 120 m starts the next, whose 4th frame is 90 m on, ...
    assert stretch(t, steps_30m, 100.0, 10) == [0, 0, 0, 0, 1, 1, 1, 1, 2]
    # a car standing still for 8 frames stays in one stretch
    assert stretch(t, [np.zeros(3)] * 9, 100.0, 10) == [0] * 9
    # back and forth: travelled distance counts, not the displacement (10 m steps to and fro: 100 m at frame 10)
    zigzag = [np.array([10.0 * (i % 2), 0.0, 0.0]) for i in range(12)]
    assert stretch([float(i) for i in range(12)], zigzag, 100.0, 10) == [0] * 10 + [1, 1]
    # a time step over STRETCH_GAP_S starts a stretch; so does a switch to frames without a pose, which form
    # stretches of fallback_frames frames
    gap = [0.0, 1.0, 1.0 + evaluation_clusters.STRETCH_GAP_S + 1, 100.0]
    assert stretch([x * 1e6 for x in gap], [np.zeros(3)] * 4, 100.0, 10) == [0, 0, 1, 1]
    poses = [np.zeros(3), np.zeros(3), None, None, None, None, None, np.zeros(3)]
    assert stretch([x * 1e6 for x in range(8)], poses, 100.0, 2) == [0, 0, 1, 1, 2, 2, 3, 4]


def test_frame_clusters_label_test_targets_by_scene_or_stretch_of_their_run():
    robotcar = _frames_table([
        ("robotcar", "run-b", "b2", 2.0, 250.0, "test", "target"),
        ("robotcar", "run-b", "b0", 0.0, 0.0, "test", "target"),
        ("robotcar", "run-b", "b1", 1.0, 50.0, "test", "target"),
        ("robotcar", "run-b", "bn", 1.5, 60.0, "test", "neighbour"),
        ("robotcar", "run-b", "bt", 3.0, 300.0, "train", "target"),
        ("robotcar", "run-a", "a0", 5.0, None, "test", "target"),
        ("robotcar", "run-a", "a1", 6.0, None, "test", "target"),
    ])
    assert evaluation_clusters.frame_clusters(robotcar, 100.0, 1) == {
        "b0": "run-b/0", "b1": "run-b/0", "b2": "run-b/1", "a0": "run-a/0", "a1": "run-a/1"}
    nuscenes = _frames_table([("nuscenes", "scene-1", "t0", 0.0, 0.0, "test", "target"),
                              ("nuscenes", "scene-1", "t1", 9.0, 500.0, "test", "target"),
                              ("nuscenes", "scene-2", "t2", 0.0, 0.0, "test", "target")])
    assert evaluation_clusters.frame_clusters(nuscenes, 100.0, 10) == {"t0": "scene-1", "t1": "scene-1",
                                                                       "t2": "scene-2"}
    assert evaluation_clusters.cluster_unit("nuscenes", 100.0, 10) == "scene"


def test_sample_indices_are_evenly_spaced():
    assert sample_indices(5, 2) == [0, 4]
    assert sample_indices(7, 3) == [0, 3, 6]
    assert sample_indices(2, 5) == [0, 1]
    assert sample_indices(0, 2) == [] and sample_indices(4, 0) == []


def test_a_monodepth2_weights_folder_loads_and_evaluates_as_a_metric_model(frames, tmp_path):
    torch.manual_seed(1)
    net = DepthNet(ModelConfig(gcpa=False)).eval()
    folder = tmp_path / "weights_19"
    folder.mkdir()
    torch.save({**net.encoder.state_dict(), "height": SIZE[1], "width": SIZE[0], "use_stereo": False},
               folder / "encoder.pth")
    torch.save(net.decoder.state_dict(), folder / "depth.pth")
    loaded, meta = load_depth_model(folder)
    assert meta["kind"] == "monodepth2" and meta["size"] == list(SIZE) and meta["backbone"] == "ResNet18"
    assert meta["prompt_module"] is None
    image = torch.rand(1, 3, SIZE[1], SIZE[0])
    np.testing.assert_array_equal(predict_depth(loaded, image, 0.1, 100.0), predict_depth(net, image, 0.1, 100.0))
    result = run_evaluation(folder, frames, "robotcar", EvalConfig(scaling="none", mean_depth_baseline=False),
                            progress=False)
    assert set(result.baselines) == {"flat"}
    for condition in CONDITIONS:
        assert result.metrics[condition]["counts"]["60m"]["ratio_median"] == 1.0
        assert result.metrics[condition]["60m"]["abs_rel"] > 0


def test_a_model_file_round_trips(model_file):
    net, meta = load_depth_model(model_file)
    assert not net.training
    assert meta["pose_source"] == "gt" and meta["train_data"] == "translated" and meta["profile"] == "tiny"
    assert (meta["min_depth"], meta["max_depth"]) == (0.1, 100.0)


# --------------------------------------------------------------------------------------------------
# Test-time translation (Table 1's Monodepth2 + CycleGAN)
# --------------------------------------------------------------------------------------------------


def _night_targets(frames: Path) -> pd.DataFrame:
    from pipeline.data.manifest import read_frames

    df, _ = read_frames(frames / "frames.parquet")
    return df[(df["split"] == "test") & (df["role"] == "target") & (df["condition"] == "night")]


def _write_translations(frames: Path, root: Path, image_of) -> None:
    """``root/night/<image>`` = ``image_of(rel)`` for every night test target, plus a translation record."""
    import cv2

    night = _night_targets(frames)
    for rel in night["image"]:
        (root / "night" / rel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / "night" / rel), cv2.cvtColor(image_of(rel), cv2.COLOR_RGB2BGR))
    record = {"dataset": "robotcar", "target": "night", "condition": "night", "source": "test",
              "checkpoint_sha256": "x", "images": len(night), "frame_ids": list(night["frame_id"])}
    (root / "night" / "translated.json").write_text(json.dumps(record))


def test_translate_test_stage_translates_only_the_night_test_targets(runner, frames, tmp_path):
    from pipeline.data.images import read_rgb
    from pipeline.models.cyclegan import ResnetGenerator
    from stages.cli import app

    torch.manual_seed(0)
    ckpt = tmp_path / "latest_net_G_B.pth"
    torch.save(ResnetGenerator(8, 2).state_dict(), ckpt)
    out = tmp_path / "test-time" / "robotcar" / "night"
    args = ["gan", "translate-test", "--dataset", "robotcar", "--target", "night", "--checkpoint", str(ckpt),
            "--frames", str(frames), "--out", str(out), "--params", str(PARAMS)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    night = _night_targets(frames)
    written = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.suffix != ".json")
    assert written == sorted(night["image"]) and len(written) > 0
    record = json.loads((out / "translated.json").read_text())
    assert record["images"] == len(night) and record["frame_ids"] == list(night.sort_values("image")["frame_id"])
    for rel in night["image"]:
        original, translated = read_rgb(frames / rel), read_rgb(out / rel)
        assert translated.shape == original.shape and not np.array_equal(translated, original)

    pre = runner.invoke(app, [*args, "--set", "translation.source=precomputed"])
    assert pre.exit_code == 0, pre.output
    assert json.loads((out / "translated.json").read_text())["source"] == "unavailable"
    assert not [p for p in out.rglob("*") if p.suffix != ".json"]
    bad = runner.invoke(app, [a if a != str(ckpt) else str(tmp_path / "nope.pth") for a in args])
    assert bad.exit_code != 0 and "Traceback" not in bad.output


def test_test_time_translation_replaces_the_night_images_only(frames, model_file, tmp_path):
    from pipeline.data.images import read_rgb

    cfg = EvalConfig(bootstrap_resamples=10)
    on = EvalConfig(bootstrap_resamples=10, test_time_translation=True)
    plain = run_evaluation(model_file, frames, "robotcar", cfg, progress=False)
    _write_translations(frames, tmp_path / "copies", lambda rel: read_rgb(frames / rel))
    same = run_evaluation(model_file, frames, "robotcar", on, progress=False, test_time_dir=tmp_path / "copies")
    assert same.per_image == plain.per_image  # identical images: identical scores
    assert same.test_time_translation == {"night": {"target": "night", "images": len(_night_targets(frames)),
                                                    "checkpoint_sha256": "x"}}
    assert any("test-time translation" in n for n in same.notes)

    _write_translations(frames, tmp_path / "bright", lambda rel: np.clip(read_rgb(frames / rel).astype(int) * 3,
                                                                         0, 255).astype(np.uint8))
    ignored = run_evaluation(model_file, frames, "robotcar", cfg, progress=False, test_time_dir=tmp_path / "bright")
    assert ignored.per_image == plain.per_image  # the flag off: the folder is not read
    bright = run_evaluation(model_file, frames, "robotcar", on, progress=False, test_time_dir=tmp_path / "bright")
    rows = {c: [r for r in bright.per_image if r["condition"] == c] for c in CONDITIONS}
    before = {c: [r for r in plain.per_image if r["condition"] == c] for c in CONDITIONS}
    assert rows["day"] == before["day"]
    assert [r["abs_rel"] for r in rows["night"]] != [r["abs_rel"] for r in before["night"]]


def test_test_time_translation_refuses_missing_stale_or_unavailable_translations(frames, model_file, tmp_path):
    from pipeline.data.errors import DataError
    from pipeline.data.images import read_rgb

    on = EvalConfig(bootstrap_resamples=10, test_time_translation=True)
    with pytest.raises(DataError, match="no folder of test-time translations"):
        run_evaluation(model_file, frames, "robotcar", on, progress=False)
    with pytest.raises(DataError, match="run the gan_translate_test stage"):
        run_evaluation(model_file, frames, "robotcar", on, progress=False, test_time_dir=tmp_path / "none")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match=r"no test-time translation for the test condition\(s\) \['night'\]"):
        run_evaluation(model_file, frames, "robotcar", on, progress=False, test_time_dir=tmp_path / "empty")
    root = tmp_path / "stale"
    _write_translations(frames, root, lambda rel: read_rgb(frames / rel))
    gone = root / "night" / _night_targets(frames)["image"].iloc[-1]
    gone.unlink()
    with pytest.raises(DataError, match="re-run gan_translate_test") as e:
        run_evaluation(model_file, frames, "robotcar", on, progress=False, test_time_dir=root)
    assert str(gone) in str(e.value)
    (root / "night" / "translated.json").write_text(json.dumps({"source": "unavailable", "reason": "precomputed"}))
    with pytest.raises(DataError, match="precomputed"):
        run_evaluation(model_file, frames, "robotcar", on, progress=False, test_time_dir=root)


# --------------------------------------------------------------------------------------------------
# Known answers through the stage
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("c", [0.5, 1.25, 10.0])
def test_an_oracle_times_a_constant_scores_zero_scaled_and_its_error_unscaled(frames, c):
    """c = 10 puts most raw predictions beyond ADDS's 80 m clamp: only scaling before clamping (the ADDS order)
    gives 0 there; unscaled, only c * cap <= 80 m keeps the clamp out of the |1 - c| answer."""
    test_set = read_test_set(frames, "robotcar")
    scaled_oracle = {f.frame_id: c * load_gt(f, test_set) for f in test_set.frames}
    clusters = _clusters(frames)
    median = evaluate_predictions(test_set, scaled_oracle.items(), EvalConfig(scaling="median"), "robotcar_adds",
                                  clusters=clusters)
    none = evaluate_predictions(test_set, scaled_oracle.items(), EvalConfig(scaling="none"), "robotcar_adds",
                                clusters=clusters)
    for condition in CONDITIONS:
        for cap in CAPS:
            assert median.metrics[condition][cap]["abs_rel"] == pytest.approx(0.0, abs=1e-12)
            assert median.metrics[condition]["counts"][cap]["ratio_median"] == pytest.approx(1 / c, rel=1e-12)
            # unscaled: |c gt - gt| / gt = |1 - c| at every pixel while c * cap stays inside the 80 m clamp
            if c * float(cap.rstrip("m")) <= 80.0:
                assert none.metrics[condition][cap]["abs_rel"] == pytest.approx(abs(1 - c), rel=1e-12)
            assert none.metrics[condition]["counts"][cap]["ratio_median"] == 1.0


def _constant_depth_model(path: Path, depth_m: float) -> Path:
    """A model file whose depth head outputs the same depth everywhere (zero weights, bias = its logit)."""
    torch.manual_seed(0)
    cfg = ModelConfig()
    net = DepthNet(cfg)
    p = (1 / depth_m - 1 / cfg.max_depth) / (1 / cfg.min_depth - 1 / cfg.max_depth)
    head = net.decoder.dispconv(0).conv
    with torch.no_grad():
        head.weight.zero_()
        head.bias.fill_(float(np.log(p / (1 - p))))
    torch.save({"format": "promptmono-depth/1", "dataset": "robotcar", "size": list(SIZE), "depth": net.state_dict(),
                "pose": None, "params": {"model": to_dict(cfg), "train": {"data": "translated", "profile": "tiny"},
                                         "pose": {"source": "gt"}}, "steps": 0}, path)
    return path


def test_the_cli_scores_a_constant_depth_model_as_the_hand_computed_figures(frames, tmp_path):
    """Through the CLI and metrics/<dataset>.json: a model that predicts 20 m everywhere is the flat baseline
    after median scaling (ratio = median GT / 20 per image) and, with eval.scaling none, scores the mean of
    |20 - gt| / gt over the pixels the ADDS protocol keeps (computed here from the GT files)."""
    model = _constant_depth_model(tmp_path / "model.pt", 20.0)
    test_set = read_test_set(frames, "robotcar")
    docs = {}
    for scaling in ("median", "none"):
        metrics = tmp_path / scaling / "robotcar.json"
        args = ["evaluate", "--dataset", "robotcar", "--frames", str(frames), "--model", str(model),
                "--metrics", str(metrics), "--report", str(tmp_path / scaling / "r.md"), "--qualitative",
                str(tmp_path / scaling / "q.png"), "--bins-csv", str(tmp_path / scaling / "b.csv"),
                "--device", "cpu", "--params", str(PARAMS), "--set", f"eval.scaling={scaling}",
                "--set", "eval.bootstrap_resamples=20"]
        result = CliRunner().invoke(_app(), args)
        assert result.exit_code == 0, result.output
        docs[scaling] = json.loads(metrics.read_text())
    for condition in CONDITIONS:
        gts = [load_gt(f, test_set) for f in test_set.of(condition)]
        ratios = [float(np.median(g[g > 0]) / 20.0) for g in gts]
        for cap_m, cap in zip((40.0, 60.0), CAPS):
            scaled, flat = docs["median"][condition][cap], docs["median"]["baselines"]["flat"][condition][cap]
            for m in METRIC_NAMES:
                assert scaled[m] == pytest.approx(flat[m], rel=1e-5, abs=1e-9), (condition, cap, m)
            counts = docs["median"][condition]["counts"][cap]
            assert counts["ratio_median"] == pytest.approx(float(np.median(ratios)), rel=1e-5)
            per_image = [float(np.mean(np.abs(20.0 - g[(g > 0) & (g <= cap_m)]) / g[(g > 0) & (g <= cap_m)]))
                         for g in gts if ((g > 0) & (g <= cap_m)).any()]
            assert docs["none"][condition][cap]["abs_rel"] == pytest.approx(float(np.mean(per_image)), rel=1e-5)
            assert docs["none"][condition]["counts"][cap]["ratio_median"] == 1.0
    assert docs["none"]["scaling"] == "none" and docs["median"]["scaling"] == "median"


def test_the_cli_reads_test_time_translations_only_when_asked(frames, model_file, tmp_path):
    """The stage passes --test-time-translations through: with eval.test_time_translation=true the night
    scores change and metrics/<dataset>.json records which images were replaced; without it, nothing."""
    from pipeline.data.images import read_rgb

    root = tmp_path / "test-time"
    _write_translations(frames, root, lambda rel: np.clip(read_rgb(frames / rel).astype(int) * 3, 0, 255)
                        .astype(np.uint8))
    docs = {}
    for flag in ("false", "true"):
        metrics = tmp_path / flag / "robotcar.json"
        args = ["evaluate", "--dataset", "robotcar", "--frames", str(frames), "--model", str(model_file),
                "--test-time-translations", str(root), "--metrics", str(metrics), "--report",
                str(tmp_path / flag / "r.md"), "--qualitative", str(tmp_path / flag / "q.png"), "--bins-csv",
                str(tmp_path / flag / "b.csv"), "--device", "cpu", "--params", str(PARAMS),
                "--set", f"eval.test_time_translation={flag}", "--set", "eval.bootstrap_resamples=20"]
        result = CliRunner().invoke(_app(), args)
        assert result.exit_code == 0, result.output
        docs[flag] = json.loads(metrics.read_text())
    assert "test_time_translation" not in docs["false"]
    assert docs["true"]["test_time_translation"]["night"]["images"] == len(_night_targets(frames))
    assert docs["true"]["day"]["60m"] == docs["false"]["day"]["60m"]
    assert docs["true"]["night"]["60m"]["abs_rel"] != docs["false"]["night"]["60m"]["abs_rel"]
    assert "test-time translation" in (tmp_path / "true" / "r.md").read_text()
