"""The training stage: sampler, augmentation, dataset, the siamese step, the CLI run,
determinism, exact resume after SIGKILL and a 2-process torchrun (gloo) run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.config import AugmentConfig, LossConfig, ModelConfig, load_params
from pipeline.config.schema import ConfigError
from pipeline.train.augment import colour_jitter, draw_augmentation, flip_pose, hsv_to_rgb, rgb_to_hsv
from pipeline.train.sampler import epoch_batches
from tests.conftest import PARAMS, REPO, TINY_TRAIN


def _train_args(inp: dict, out: Path, ckpt: Path, *extra: str) -> list[str]:
    return ["train", "--dataset", "robotcar", "--frames", str(inp["frames"]), "--pairs", str(inp["pairs"]),
            "--out", str(out), "--checkpoints", str(ckpt), "--device", "cpu", "--params", str(PARAMS),
            *TINY_TRAIN, *extra]


def _state(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


def _same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# --------------------------------------------------------------------------------------------------
# Pure parts
# --------------------------------------------------------------------------------------------------


def test_epoch_batches_are_deterministic_balanced_and_cover_the_samples():
    probs = {"identity": 0.5, "night": 0.5}
    a = epoch_batches(10, 4, epoch=3, seed=1, view_seed=2, probabilities=probs)
    assert a == epoch_batches(10, 4, epoch=3, seed=1, view_seed=2, probabilities=probs)
    assert a != epoch_batches(10, 4, epoch=4, seed=1, view_seed=2, probabilities=probs)
    assert len(a) == 2 and all(len(b) == 4 for b in a)  # drop_last
    rows = [r for b in a for r, _, _ in b]
    assert len(set(rows)) == 8  # a permutation: no sample twice in an epoch
    assert all(Counter(v for _, v, _ in b) == {"identity": 2, "night": 2} for b in a)
    longer = epoch_batches(10, 4, epoch=0, seed=1, view_seed=2, probabilities=probs, steps_per_epoch=7)
    assert len(longer) == 7


def test_hsv_round_trip_and_jitter_identity():
    img = torch.rand(2, 3, 8, 9, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(hsv_to_rgb(rgb_to_hsv(img)), img, atol=1e-5)
    neutral = (("brightness", 1.0), ("contrast", 1.0), ("saturation", 1.0), ("hue", 0.0))
    assert torch.allclose(colour_jitter(img, neutral), img, atol=1e-5)
    bright = colour_jitter(img, (("brightness", 1.2),))
    assert torch.allclose(bright, (img * 1.2).clamp(0, 1))
    grey = colour_jitter(img, (("saturation", 0.0),))
    assert torch.allclose(grey[:, 0], grey[:, 1], atol=1e-6) and torch.allclose(grey[:, 1], grey[:, 2], atol=1e-6)


def test_augmentation_draw_probabilities():
    cfg = AugmentConfig()
    draws = [draw_augmentation(cfg, np.random.default_rng([0, i])) for i in range(400)]
    assert 0.4 < np.mean([d.flip for d in draws]) < 0.6
    assert 0.4 < np.mean([d.colour is not None for d in draws]) < 0.6
    assert draw_augmentation(cfg, np.random.default_rng(0), enabled=False).colour is None


def test_flipped_pose_explains_the_mirrored_motion():
    """A point seen by the flipped cameras is the mirror (x -> -x) of the point in the original ones."""
    rng = np.random.default_rng(0)
    from pipeline.geometry.transforms import euler_to_matrix

    poses = []
    for _ in range(2):
        t = np.eye(4)
        t[:3, :3] = euler_to_matrix(*rng.normal(0, 0.1, 3))
        t[:3, 3] = rng.normal(0, 1, 3)
        poses.append(t)
    rel = np.linalg.inv(poses[1]) @ poses[0]
    rel_f = np.linalg.inv(flip_pose(poses[1])) @ flip_pose(poses[0])
    p = np.array([1.0, -0.5, 8.0, 1.0])
    s = np.diag([-1.0, 1, 1, 1])
    assert np.allclose(rel_f @ (s @ p), s @ (rel @ p))


def test_dataset_item_shapes_and_flip_mirrors_intrinsics(tiny_robotcar):
    from pipeline.data.manifest import read_frames
    from pipeline.data.pairs import read_pairs
    from pipeline.train.dataset import TrainDataset
    from pipeline.train.samples import training_table

    frames, _ = read_frames(tiny_robotcar["frames"] / "frames.parquet")
    pairs, meta = read_pairs(tiny_robotcar["pairs"])
    table, poses, probs, hard = training_table("translated", pairs, meta, frames, tiny_robotcar["frames"])
    assert probs == {"identity": 0.5, "night": 0.5} and len(table) == len(pairs)
    never = AugmentConfig(colour_probability=0.0, flip_probability=0.0)
    always = AugmentConfig(colour_probability=0.0, flip_probability=1.0)
    plain = TrainDataset(table, poses, hard, (96, 64), never, 0)[(0, "night", 0)]
    flipped = TrainDataset(table, poses, hard, (96, 64), always, 0)[(0, "night", 0)]
    assert plain["hard"].shape == (3, 64, 96) and plain["easy"].shape == (3, 3, 64, 96)
    assert plain["translated"] and not TrainDataset(table, poses, hard, (96, 64), never, 0)[(0, "identity", 0)][
        "translated"]
    assert torch.equal(flipped["easy"], plain["easy"].flip(-1))
    assert flipped["K"][0, 2] == pytest.approx(95 - plain["K"][0, 2].item())
    # K scaled from 512x256 with pixel centres at integers
    assert plain["K"][0, 0] == pytest.approx(table["fx"][0] * 96 / 512, rel=1e-6)
    cached = TrainDataset(table, poses, hard, (96, 64), AugmentConfig(), 0, cache_bytes=2**26)
    uncached = TrainDataset(table, poses, hard, (96, 64), AugmentConfig(), 0)
    for key in [(0, "night", 0), (1, "identity", 0), (0, "night", 1), (0, "night", 0)]:  # hits after the first
        a, b = cached[key], uncached[key]
        assert all(torch.equal(a[k], b[k]) for k in a)
    assert cached.cache.used > 0 and len(cached.cache.images) >= 4
    night_only = training_table("night", pairs, meta, frames, tiny_robotcar["frames"])
    assert night_only[2] == {"identity": 1.0} and night_only[0]["easy_target"].str.contains("2014-12-16").all()


# --------------------------------------------------------------------------------------------------
# The siamese step
# --------------------------------------------------------------------------------------------------


def _batch(tiny_robotcar, views=("night", "identity")):
    from pipeline.data.manifest import read_frames
    from pipeline.data.pairs import read_pairs
    from pipeline.train.dataset import TrainDataset
    from pipeline.train.samples import training_table

    frames, _ = read_frames(tiny_robotcar["frames"] / "frames.parquet")
    pairs, meta = read_pairs(tiny_robotcar["pairs"])
    table, poses, _, hard = training_table("translated", pairs, meta, frames, tiny_robotcar["frames"])
    ds = TrainDataset(table, poses, hard, (96, 64), AugmentConfig(), 0)
    items = [ds[(i, v, 0)] for i, v in enumerate(views)]
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def test_easy_branch_gets_no_gradient_and_sd_is_zero_for_identical_views(tiny_robotcar):
    from pipeline.models.depth_net import DepthNet
    from pipeline.train.step import training_losses

    torch.manual_seed(0)
    net = DepthNet(ModelConfig())
    batch = _batch(tiny_robotcar)
    batch["hard"] = batch["hard"].clone().requires_grad_(True)
    batch["easy_aug"] = batch["easy_aug"].clone().requires_grad_(True)
    out = training_losses(batch, net, None, ModelConfig(), LossConfig(), "gt")
    out.loss.backward()
    assert batch["hard"].grad is not None and batch["hard"].grad.abs().sum() > 0
    assert batch["easy_aug"].grad is None  # the easy branch and the GT pose touch no gradient
    # the stand-in translations are copies of the day images: L_sd must be exactly zero
    assert all(out.logs[f"distillation/{s}"] == 0.0 for s in range(4))
    assert np.isfinite(out.logs["total"])


def test_velocity_term_joins_the_loss_at_its_start_step(tiny_robotcar):
    from pipeline.config import PoseConfig
    from pipeline.models.depth_net import DepthNet
    from pipeline.models.pose import PoseNet
    from pipeline.train.step import training_losses

    torch.manual_seed(0)
    net, pose = DepthNet(ModelConfig(gcpa=False)), PoseNet(PoseConfig(identity_init=False))
    batch = _batch(tiny_robotcar, ("identity", "identity"))
    on = LossConfig(velocity_weight=0.5, velocity_start_step=5)
    off = LossConfig(velocity_weight=0.0)

    def total(cfg, step):
        gen = torch.Generator().manual_seed(0)
        return training_losses(batch, net, pose, ModelConfig(gcpa=False), cfg, "learned", gen, step=step).logs

    before, at, without = total(on, 4), total(on, 5), total(off, 5)
    assert before["velocity"] == pytest.approx(at["velocity"]) and at["velocity"] > 0  # logged either way
    assert before["total"] == pytest.approx(without["total"], rel=1e-6)
    assert at["total"] == pytest.approx(without["total"] + 0.5 * at["velocity"], rel=1e-6)
    ramped = LossConfig(velocity_weight=0.4, velocity_start_step=5, velocity_ramp_steps=4)
    half = total(ramped, 6)  # the second ramp step: weight 0.4 * 2 / 4
    assert half["velocity_weight"] == pytest.approx(0.2)
    assert half["total"] == pytest.approx(without["total"] + 0.2 * half["velocity"], rel=1e-6)


def test_velocity_weight_ramps_linearly_from_its_start_step():
    cfg = LossConfig(velocity_weight=0.2, velocity_start_step=150, velocity_ramp_steps=250)
    assert [cfg.velocity_weight_at(s) for s in (0, 149)] == [0.0, 0.0]
    assert cfg.velocity_weight_at(150) == pytest.approx(0.2 / 250)
    assert cfg.velocity_weight_at(274) == pytest.approx(0.1)
    assert cfg.velocity_weight_at(399) == pytest.approx(0.2)
    assert cfg.velocity_weight_at(10_000) == pytest.approx(0.2)
    step_on = LossConfig(velocity_weight=0.2, velocity_start_step=150)
    assert (step_on.velocity_weight_at(149), step_on.velocity_weight_at(150)) == (0.0, 0.2)
    with pytest.raises(ConfigError, match="velocity_ramp_steps"):
        LossConfig(velocity_ramp_steps=-1)


def test_velocity_term_pulls_the_learned_translation_towards_the_ego_motion(tiny_robotcar):
    from pipeline.config import PoseConfig
    from pipeline.models.depth_net import DepthNet
    from pipeline.models.pose import PoseNet
    from pipeline.train.step import training_losses

    torch.manual_seed(0)
    net, pose = DepthNet(ModelConfig(gcpa=False)), PoseNet(PoseConfig())
    batch = _batch(tiny_robotcar, ("identity", "identity"))
    opt = torch.optim.Adam(pose.parameters(), lr=1e-3)
    loss_cfg = LossConfig(velocity_weight=1.0, photometric_weight=0.0, smoothness_weight=0.0, sd_weight=0.0)
    logs = []
    for _ in range(15):
        out = training_losses(batch, net, pose, ModelConfig(gcpa=False), loss_cfg, "learned")
        opt.zero_grad()
        out.loss.backward()
        opt.step()
        logs.append(out.logs)
    assert logs[0]["translation_m"] < 1e-3  # identity-initialised pose head: ~no motion at start
    assert logs[-1]["velocity"] < 0.5 * logs[0]["velocity"]
    assert logs[-1]["translation_m"] > 0.3 * float(batch["translation_m"].mean())


# --------------------------------------------------------------------------------------------------
# The stage: run, determinism, resume after SIGKILL, torchrun
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def first_run(runner, tiny_robotcar, build_shared):
    """One tiny training run, shared by the test workers (read-only)."""

    def build(root: Path) -> None:
        from stages.cli import app

        result = runner.invoke(app, _train_args(tiny_robotcar, root / "out", root / "ckpt", "--metrics",
                                                str(root / "metrics.json")))
        assert result.exit_code == 0, result.output

    return build_shared("train_first_run", build)


def test_train_stage_writes_model_summary_and_checkpoint(first_run):
    import json

    from pipeline.models.checkpoint import read_model

    model = read_model(first_run / "out" / "model.pt")
    assert model["dataset"] == "robotcar" and model["size"] == [96, 64] and model["steps"] == 6
    assert any(k.startswith("decoder.prompt.") for k in model["depth"])  # GCPA on by default
    summary = json.loads((first_run / "out" / "train.json").read_text())
    assert summary["steps"] == 6 and len(summary["curve"]) == 6 and summary["pose_source"] in ("learned", "gt")
    assert (first_run / "ckpt" / "last.pt").is_file()
    assert (first_run / "out" / "dvclive" / "metrics.json").is_file()
    metrics = json.loads((first_run / "metrics.json").read_text())
    assert metrics["steps"] == 6
    # the thread counts the run used are in the stage metrics (TINY_TRAIN pins train.threads=1), not in the
    # cached train.json: they change float rounding, not what the run is
    assert metrics["threads"] == {"0": 1} and "threads" not in summary


def test_two_runs_with_the_same_params_give_identical_weights(runner, tiny_robotcar, first_run, tmp_path):
    from stages.cli import app

    result = runner.invoke(app, _train_args(tiny_robotcar, tmp_path / "out", tmp_path / "ckpt"))
    assert result.exit_code == 0, result.output
    a, b = _state(first_run / "out" / "model.pt"), _state(tmp_path / "out" / "model.pt")
    assert _same_weights(a["depth"], b["depth"])
    other = runner.invoke(app, _train_args(tiny_robotcar, tmp_path / "o2", tmp_path / "c2", "--set", "train.seed=1"))
    assert other.exit_code == 0
    assert not _same_weights(a["depth"], _state(tmp_path / "o2" / "model.pt")["depth"])


def test_run_only_keys_do_not_change_the_resume_fingerprint():
    from pipeline.train.loop import run_fingerprint_sections, trained_sections

    a = load_params(PARAMS, ["train.workers=0", "train.image_cache_mb=0"])
    b = load_params(PARAMS, ["train.workers=2", "train.image_cache_mb=64", "train.threads=1"])
    c = load_params(PARAMS, ["train.seed=5"])
    fa, fb, fc = (run_fingerprint_sections(trained_sections(p)) for p in (a, b, c))
    assert fa == fb and fa != fc


def test_a_finished_checkpoint_of_other_params_is_not_resumed(runner, tiny_robotcar, first_run, tmp_path):
    import shutil

    from stages.cli import app

    shutil.copytree(first_run / "ckpt", tmp_path / "ckpt")
    result = runner.invoke(app, _train_args(tiny_robotcar, tmp_path / "out", tmp_path / "ckpt",
                                            "--set", "loss.smoothness_weight=0.01"))
    assert result.exit_code == 0 and "starting afresh" in result.output


@pytest.mark.parametrize("teacher", ["self", "ema"])
def test_sigkill_then_resume_ends_with_the_uninterrupted_weights(runner, tiny_robotcar, first_run, tmp_path, teacher):
    """Kill the stage (SIGKILL) after its 2nd checkpoint, re-run it: final weights equal an uninterrupted
    run's (first_run's; with the EMA teacher of L_sd, whose state the checkpoint must carry, a fresh one)."""
    extra = ("--set", f"loss.sd_teacher={teacher}")
    reference_out = first_run / "out"
    if teacher != "self":
        from stages.cli import app

        reference_out = tmp_path / "reference"
        result = runner.invoke(app, _train_args(tiny_robotcar, reference_out, tmp_path / "ref_ckpt", *extra))
        assert result.exit_code == 0, result.output
        ckpt_state = _state(tmp_path / "ref_ckpt" / "last.pt")
        assert ckpt_state["teacher"] is not None
        assert not _same_weights(ckpt_state["teacher"], ckpt_state["depth"])  # it lags the student
    args = [sys.executable, "-m", "stages", *_train_args(tiny_robotcar, tmp_path / "out", tmp_path / "ckpt", *extra),
            "--metrics", str(tmp_path / "metrics.json")]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    ckpt = tmp_path / "ckpt" / "last.pt"
    deadline = time.time() + 120
    killed_at = None
    while time.time() < deadline and proc.poll() is None:
        if ckpt.is_file():
            step = _state(ckpt)["step"]
            if step >= 2:
                proc.send_signal(signal.SIGKILL)
                killed_at = step
                break
        time.sleep(0.05)
    proc.wait(30)
    assert killed_at is not None, "the run ended before it could be killed"
    total = 6  # TINY_TRAIN: 2 epochs of 3 steps
    assert killed_at < total, f"killed at step {killed_at}: too late for the resume to have work to do"
    assert not (tmp_path / "out" / "model.pt").exists()
    done = subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"at step {killed_at}/{total}" in done.stdout + done.stderr
    assert json.loads((tmp_path / "metrics.json").read_text())["resumed_from"] == killed_at
    # the cached output holds nothing run-dependent: the resumed run's train.json is the uninterrupted one's
    summary = json.loads((tmp_path / "out" / "train.json").read_text())
    assert "resumed_from" not in summary and summary == json.loads((reference_out / "train.json").read_text())
    resumed, reference = _state(tmp_path / "out" / "model.pt"), _state(reference_out / "model.pt")
    assert _same_weights(resumed["depth"], reference["depth"])


def test_torchrun_two_cpu_processes_train_and_write_one_checkpoint(tiny_robotcar, tmp_path):
    """DDP over gloo with both nets wrapped (learned pose + velocity term): 3 steps, one checkpoint file."""
    args = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", "-m", "stages",
            *_train_args(tiny_robotcar, tmp_path / "out", tmp_path / "ckpt", "--set",
                         "train.profiles.tiny.epochs=1", "--set", "pose.source=learned",
                         "--set", "loss.velocity_weight=0.05")]
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    done = subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    state = _state(tmp_path / "ckpt" / "last.pt")
    # one checkpoint file (rank 0 writes it) and rank 0's dvclive logs, which the output folder gets at the end
    assert state["step"] == 3 and sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["dvclive", "last.pt"]
    assert (tmp_path / "out" / "dvclive" / "metrics.json").is_file()
    model = _state(tmp_path / "out" / "model.pt")
    assert model["steps"] == 3 and model["pose"] is not None and state["pose"] is not None


def test_train_errors_are_one_line(runner, tiny_robotcar, tmp_path):
    from stages.cli import app

    bad = runner.invoke(app, _train_args(tiny_robotcar, tmp_path / "o", tmp_path / "c", "--set", "train.profile=nope"))
    assert bad.exit_code == 2 and "unknown profile 'nope'" in bad.output  # refused when params.yaml is read
    big = runner.invoke(app, _train_args(tiny_robotcar, tmp_path / "o", tmp_path / "c", "--set",
                                         "train.profiles.tiny.steps_per_epoch=null", "--set",
                                         "train.profiles.tiny.batch_size=64"))
    assert big.exit_code == 1 and "no full batch" in big.output


@pytest.mark.parametrize("where", ["loss", "gradient"])
def test_divergence_stops_at_once_keeps_the_last_good_checkpoint_and_says_how_to_continue(
        runner, tiny_robotcar, tmp_path, monkeypatch, where):
    """Step 4 of 6 goes non-finite (its loss, or only its gradients): the run stops before applying it, names
    the step, keeps the step-2 checkpoint untouched and writes no model."""
    import pipeline.train.loop as loop
    from stages.cli import app

    real = loop.training_losses

    def poisoned(*args, step, **kwargs):
        outs = real(*args, step=step, **kwargs)
        if step == 3:  # the 4th step (0-based)
            if where == "loss":
                outs.loss = outs.loss * float("nan")
                outs.logs["total"] = float("nan")
            else:  # a finite loss whose backward is not: d sqrt(u)/du at u = 0 is inf, times du/dw = 0 -> nan
                weight = next(args[1].parameters())  # the depth net
                outs.loss = outs.loss + torch.sqrt((weight * 0).sum())
        return outs

    monkeypatch.setattr(loop, "training_losses", poisoned)
    ckpt = tmp_path / "c"
    result = runner.invoke(app, _train_args(tiny_robotcar, tmp_path / "o", ckpt))
    assert result.exit_code == 1, result.output
    error = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(error) == 1 and "step 4: training diverged" in error[0], result.output
    assert f"{ckpt / 'last.pt'} (step 2), is kept" in error[0] and "train.profiles.tiny.lr" in error[0]
    state = _state(ckpt / "last.pt")
    assert state["step"] == 2 and all(torch.isfinite(v).all() for v in state["depth"].values() if v.is_floating_point())
    assert not (tmp_path / "o" / "model.pt").exists()


def test_params_file_parses_with_every_profile():
    p = load_params(PARAMS)
    for name in p.train.profiles:
        assert p.train.selected(name).size_of("robotcar")


class _TrueMotionPoseNet(torch.nn.Module):
    """A stand-in pose net that outputs the true motion of the batch's pairs, in the order and convention
    `source_poses` asks for: (prev, target) -> T_target_prev (inverted by the step), (target, next) ->
    T_next_target."""

    def __init__(self, t_world: torch.Tensor) -> None:
        super().__init__()
        from scipy.spatial.transform import Rotation

        from pipeline.geometry.warp import relative_pose

        motions = [relative_pose(t_world[:, 1], t_world[:, 0]), relative_pose(t_world[:, 0], t_world[:, 2])]
        m = torch.cat(motions).double()
        self.axisangle = torch.from_numpy(Rotation.from_matrix(m[:, :3, :3].numpy()).as_rotvec()).float()
        self.translation = m[:, :3, 3].float()
        self.calls = 0

    def forward(self, frame_a, frame_b):
        self.calls += 1
        assert frame_a.shape[0] == self.translation.shape[0]
        return self.axisangle, self.translation


def test_a_pose_net_that_outputs_the_true_motion_reproduces_the_gt_pose_transforms_and_loss(tiny_robotcar):
    from pipeline.geometry.warp import relative_pose
    from pipeline.models.depth_net import DepthNet
    from pipeline.train.step import SOURCES, source_poses, training_losses

    torch.manual_seed(0)
    net = DepthNet(ModelConfig(gcpa=False))
    batch = _batch(tiny_robotcar)
    t_world = batch["T_world_cam"]
    stub = _TrueMotionPoseNet(t_world)
    learned, _ = source_poses(batch, stub, "learned")
    gt, _ = source_poses(batch, None, "gt")
    for s in SOURCES:
        expected = torch.linalg.inv(t_world[:, s]) @ t_world[:, 0]  # inv(T_world_source) @ T_world_target
        assert torch.allclose(gt[s].double(), expected, atol=1e-6)
        assert torch.allclose(learned[s].double(), expected, atol=1e-5)
        assert torch.allclose(relative_pose(t_world[:, 0], t_world[:, s]).double(), expected, atol=1e-9)
    gen = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    out_gt = training_losses(batch, net, None, ModelConfig(gcpa=False), LossConfig(), "gt", gen())
    out_learned = training_losses(batch, net, stub, ModelConfig(gcpa=False), LossConfig(), "learned", gen())
    assert out_learned.logs["total"] == pytest.approx(out_gt.logs["total"], rel=1e-5)
    # and the diagnostics see a perfect pose
    assert out_learned.logs["pose/translation_ratio"] == pytest.approx(1.0, abs=1e-4)
    assert out_learned.logs["pose/translation_cosine"] == pytest.approx(1.0, abs=1e-4)
    assert out_learned.logs["pose/rotation_error_deg"] < 0.05
    assert "pose/translation_ratio" not in out_gt.logs and "depth/median" in out_gt.logs


def test_learned_pose_trains_end_to_end_and_evaluate_scores_the_pose_net(runner, tiny_robotcar, tmp_path):
    """`train` with pose.source=learned on the tiny world logs the pose errors; `evaluate` puts the pose net's
    test-sequence errors under `pose` in the metrics JSON and the report."""
    import json

    from stages.cli import app

    out = tmp_path / "out"
    result = runner.invoke(app, _train_args(tiny_robotcar, out, tmp_path / "ckpt", "--set", "pose.source=learned",
                                            "--set", "pose.translation_scale=1.0"))
    assert result.exit_code == 0, result.output
    curve = json.loads((out / "train.json").read_text())["curve"]
    assert all("pose/translation_ratio" in row and "automask/reprojection_fraction" in row for row in curve)
    metrics, report = tmp_path / "m.json", tmp_path / "r.md"
    result = runner.invoke(app, ["evaluate", "--dataset", "robotcar", "--frames", str(tiny_robotcar["frames"]),
                                 "--model", str(out / "model.pt"), "--metrics", str(metrics), "--report", str(report),
                                 "--qualitative", str(tmp_path / "q.png"), "--bins-csv", str(tmp_path / "b.csv"),
                                 "--device", "cpu", "--params", str(PARAMS)])
    assert result.exit_code == 0, result.output
    pose = json.loads(metrics.read_text())["pose"]
    assert set(pose) == {"day", "night"}
    for row in pose.values():
        assert row["pairs"] >= 2 and row["step_m"] > 0.1
        assert all(np.isfinite(row[k]) for k in ("translation_error_pct", "translation_ratio", "rotation_error_deg",
                                                 "alignment_scale", "aligned_translation_error_pct"))
        assert row["alignment_scale"] > 0
        lo, hi = row["ci"]["aligned_translation_error_pct"]
        assert lo <= row["aligned_translation_error_pct"] <= hi
        assert row["ate_snippet_frames"] == 3 and row["snippets"] >= 1  # the tiny test chunk has 3 frames
    assert "## Pose" in report.read_text()
