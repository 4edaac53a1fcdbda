"""CycleGAN networks, checkpoints, schedule, image pool, training and translation.

Layouts and counts: docs/reference/model.md §4 and tests/fixtures/keys/cyclegan_*.json.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from pipeline.config import GanProfile
from pipeline.data.images import read_rgb
from pipeline.models.cyclegan import (
    CheckpointError,
    NLayerDiscriminator,
    ResnetGenerator,
    count_parameters,
    load_generator,
)
from pipeline.translation.domains import Domains, domains
from pipeline.translation.images import to_tensor, to_uint8
from pipeline.translation.pool import ImagePool
from pipeline.translation.schedule import lr_factor
from pipeline.translation.stats import SetStats, distances
from pipeline.translation.train import STATE_FILE, checkpoint_name, epoch_indices, preprocess, run_train, work_folder
from pipeline.translation.translate import translate_batch, translate_folder
from tests.conftest import PARAMS

# Official state-dict layouts (key names and shapes; copies of tests/fixtures/keys/cyclegan_*.json).
KEYS = Path(__file__).resolve().parent / "fixtures" / "keys"
G9_PARAMS, G6_PARAMS, D_PARAMS = 11_378_179, 7_837_699, 2_764_737
#: a profile small enough for a test: ~0.01 M parameters, 32x32 crops
MICRO = GanProfile(ngf=4, n_blocks=1, ndf=4, n_layers_d=2, batch_size=2, preprocess="crop", crop_size=32,
                   n_epochs=2, n_epochs_decay=2, iterations_per_epoch=3, pool_size=4, sample_images=1)
MICRO_SET = [f"translation.profiles.micro.{k}={v}" for k, v in {
    "ngf": 4, "n_blocks": 1, "ndf": 4, "n_layers_d": 2, "batch_size": 2, "preprocess": "crop", "crop_size": 32,
    "n_epochs": 1, "n_epochs_decay": 1, "iterations_per_epoch": 2, "sample_images": 1}.items()
] + ["translation.profile=micro"]


def _layout(name: str) -> list[tuple[str, list[int]]]:
    path = KEYS / f"{name}.json"
    if not path.exists():
        pytest.skip(f"{path} not available")
    return [(k, s) for k, s in json.loads(path.read_text())]


def _official_state(name: str, seed: int = 0) -> dict[str, torch.Tensor]:
    """Random tensors in an official key layout (small values, so the output is not saturated)."""
    g = torch.Generator().manual_seed(seed)
    return {k: torch.randn(s, generator=g) * 0.02 for k, s in _layout(name)}


# --------------------------------------------------------------------------------------------------
# Networks and checkpoints
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("blocks, expected", [(9, G9_PARAMS), (6, G6_PARAMS)])
def test_generator_matches_the_official_layout_and_count(blocks, expected):
    net = ResnetGenerator(64, blocks)
    assert count_parameters(net) == expected
    layout = _layout(f"cyclegan_resnet_G_{blocks}blocks")
    assert [(k, list(v.shape)) for k, v in net.state_dict().items()] == layout


def test_discriminator_matches_the_official_layout_and_count():
    net = NLayerDiscriminator(64, 3)
    assert count_parameters(net) == D_PARAMS
    assert [(k, list(v.shape)) for k, v in net.state_dict().items()] == _layout("cyclegan_patchgan_D_basic")
    assert net(torch.zeros(1, 3, 256, 512)).shape == (1, 1, 30, 62)  # 70x70 patches (docs/reference/model.md §4)


def test_generator_keeps_the_input_size():
    net = ResnetGenerator(8, 2).eval()
    with torch.no_grad():
        assert net(torch.zeros(2, 3, 64, 128)).shape == (2, 3, 64, 128)
    odd = [np.random.default_rng(0).integers(0, 255, (30, 45, 3), dtype=np.uint8)]
    assert translate_batch(net, odd, torch.device("cpu"))[0].shape == (30, 45, 3)  # padded, cropped back


def test_official_checkpoint_with_stale_norm_stats_loads_strictly_and_translates(tmp_path):
    state = _official_state("cyclegan_resnet_G_9blocks")
    # 2018-era checkpoints carry InstanceNorm running stats (track_running_stats=True): stripped on load
    for norm in ("model.2", "model.10.conv_block.2", "model.20"):
        state[f"{norm}.running_mean"] = torch.zeros(64)
        state[f"{norm}.running_var"] = torch.ones(64)
        state[f"{norm}.num_batches_tracked"] = torch.tensor(7)
    path = tmp_path / "latest_net_G_A.pth"
    torch.save(state, path)
    net = load_generator(path)
    assert (net.ngf, net.n_blocks) == (64, 9)
    assert torch.equal(net.state_dict()["model.26.weight"], state["model.26.weight"])
    image = np.random.default_rng(1).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    out = translate_batch(net, [image], torch.device("cpu"))[0]
    assert out.shape == image.shape and out.dtype == np.uint8 and out.std() > 0


def test_a_pickled_object_is_refused_with_a_clear_error(tmp_path):
    path = tmp_path / "evil.pth"
    torch.save({"model.1.weight": torch.zeros(1), "opts": Path("x")}, path)  # a non-tensor class in the pickle
    with pytest.raises(CheckpointError, match="untrusted input and is refused"):
        load_generator(path)
    plain = tmp_path / "plain.pkl"
    plain.write_bytes(pickle.dumps({"a": 1}, protocol=2))
    with pytest.raises(CheckpointError, match=str(plain)):
        load_generator(plain)


def test_mismatched_keys_are_named(tmp_path):
    state = ResnetGenerator(8, 2).state_dict()
    state.pop("model.1.bias")
    state["model.99.weight"] = torch.zeros(3)
    path = tmp_path / "g.pth"
    torch.save(state, path)
    with pytest.raises(CheckpointError) as e:
        load_generator(path)
    assert "missing keys ['model.1.bias']" in str(e.value) and "unexpected keys ['model.99.weight']" in str(e.value)
    torch.save({"encoder.weight": torch.zeros(3)}, path)
    with pytest.raises(CheckpointError, match="not a CycleGAN ResNet generator"):
        load_generator(path)


# --------------------------------------------------------------------------------------------------
# Schedule, pool, data order
# --------------------------------------------------------------------------------------------------


def test_linear_lr_policy_is_constant_then_linear():
    f = [lr_factor(e, 100, 100) for e in range(1, 201)]
    assert f[0] == f[99] == 1.0  # epochs 1..100
    assert f[100] == pytest.approx(100 / 101) and f[101] == pytest.approx(99 / 101)
    assert f[199] == pytest.approx(1 / 101)  # the last epoch still trains
    assert all(a >= b for a, b in zip(f, f[1:]))
    assert [round(lr_factor(e, 2, 2), 4) for e in range(1, 5)] == [1.0, 1.0, round(2 / 3, 4), round(1 / 3, 4)]


def test_image_pool_fills_then_swaps_half_the_time():
    pool = ImagePool(3, np.random.default_rng(0))
    first = torch.arange(3.0).view(3, 1, 1, 1)
    assert torch.equal(pool.query(first), first) and len(pool.images) == 3  # filling: returned as is
    returned_old = 0
    for i in range(400):
        new = torch.full((1, 1, 1, 1), 100.0 + i)
        out = pool.query(new)
        returned_old += int(out.item() != new.item())
        assert len(pool.images) == 3
    assert 150 < returned_old < 250  # ~50 % swaps
    passthrough = ImagePool(0)
    x = torch.ones(2, 3, 4, 4)
    assert torch.equal(passthrough.query(x), x) and passthrough.images == []


def test_epoch_indices_follow_the_unaligned_dataset():
    a, b = epoch_indices(np.random.default_rng(0), 5, 8, 2, None)
    assert a.shape == b.shape == (4, 2)  # ceil(max(5, 8) / 2) iterations
    assert set(a.ravel()) <= set(range(5)) and set(b.ravel()) <= set(range(8))
    a2, _ = epoch_indices(np.random.default_rng(0), 5, 8, 2, None)
    assert np.array_equal(a, a2)
    a3, _ = epoch_indices(np.random.default_rng(0), 5, 8, 4, 7)
    assert a3.shape == (7, 4)


def test_preprocess_modes_give_square_crops():
    image = np.zeros((256, 512, 3), np.uint8)
    rng = np.random.default_rng(0)
    for mode, load in (("resize_and_crop", 286), ("scale_width_and_crop", 300), ("crop", 286)):
        prof = GanProfile(preprocess=mode, load_size=load, crop_size=64)
        assert preprocess(image, prof, rng).shape == (64, 64, 3)


# --------------------------------------------------------------------------------------------------
# Training: losses fall, translations move towards the target, restart is exact
# --------------------------------------------------------------------------------------------------


def _toy_domains(root: Path, n: int = 6) -> Domains:
    """Textured 'day' images and dim, blue-tinted 'night' versions of other textures."""
    rng = np.random.default_rng(0)
    sets = {}
    for name in ("a_train", "b_train", "a_test", "b_test"):
        paths = []
        for i in range(n):
            base = cv2.resize(rng.uniform(0, 1, (8, 12, 3)), (96, 64), interpolation=cv2.INTER_LINEAR)
            img = 0.45 + 0.5 * base if name.startswith("a") else 0.04 + 0.2 * base * np.array([0.6, 0.7, 1.0])
            path = root / name / f"{i}.png"
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), (img * 255).astype(np.uint8))
            paths.append(path)
        sets[name] = paths
    return Domains(**sets)


def _read_tsv(path: Path) -> list[float]:
    return [float(line.split("\t")[1]) for line in path.read_text().splitlines()[1:]]


def test_a_tiny_training_run_learns_the_target_domain(tmp_path):
    dom = _toy_domains(tmp_path / "data")
    prof = GanProfile(ngf=8, n_blocks=1, ndf=8, n_layers_d=2, batch_size=4, preprocess="crop", crop_size=32,
                      n_epochs=3, n_epochs_decay=3, iterations_per_epoch=12, sample_images=2)
    out = tmp_path / "gan"
    summary = run_train(prof, dom, out, seed=0, target="night", meta={"dataset": "toy", "target": "night"})
    held = summary["heldout"]
    assert held["after"]["hist_w1"] < 0.35 * held["before"]["hist_w1"], held
    assert held["after"]["luma_gap"] < 0.35 * held["before"]["luma_gap"], held
    cycle = _read_tsv(out / "dvclive" / "plots" / "metrics" / "loss" / "cycle_A.tsv")
    assert len(cycle) == prof.total_epochs and cycle[-1] < 0.6 * cycle[0]
    grids = sorted((out / "dvclive" / "plots" / "images" / "samples").glob("*.png"))
    assert [g.name for g in grids] == [f"{e:03d}.png" for e in range(1, prof.total_epochs + 1)]
    grid = read_rgb(grids[-1])
    assert grid.shape == (2 * 64, 3 * 96, 3)  # rows: held-out images; columns: day | translated | cycled
    for name in ("G_A", "G_B", "D_A", "D_B"):
        assert (out / checkpoint_name(name)).is_file()
    assert not (out / STATE_FILE).exists()  # removed once finished
    assert load_generator(out / "latest_net_G_A.pth").ngf == 8
    record = json.loads((out / "train.json").read_text())
    assert record["images"] == {"A_train": 6, "B_train": 6, "A_test": 6, "B_test": 6}


def test_training_is_deterministic_and_restartable(tmp_path):
    dom = _toy_domains(tmp_path / "data", n=3)
    meta = {"dataset": "toy", "target": "night"}
    full = tmp_path / "full"
    run_train(MICRO, dom, full, seed=3, target="night", meta=meta)

    class Stop(Exception):
        pass

    def stop_after_two(message: str) -> None:
        if message.startswith("epoch 2/"):
            raise Stop

    part = tmp_path / "part"
    with pytest.raises(Stop):
        run_train(MICRO, dom, part, seed=3, target="night", meta=meta, progress=stop_after_two)
    assert not part.exists()  # an interrupted run leaves no partial output folder ...
    assert (work_folder(part) / STATE_FILE).is_file()  # ... only its work folder, to resume from
    run_train(MICRO, dom, part, seed=3, target="night", meta=meta, resume=True)
    assert not work_folder(part).exists()
    for name in ("G_A", "G_B", "D_A", "D_B"):
        a = torch.load(full / checkpoint_name(name), weights_only=True)
        b = torch.load(part / checkpoint_name(name), weights_only=True)
        assert all(torch.equal(a[k], b[k]) for k in a), name
    assert _read_tsv(full / "dvclive/plots/metrics/loss/G.tsv") == _read_tsv(part / "dvclive/plots/metrics/loss/G.tsv")


def test_set_stats_distances():
    dark, bright = np.full((4, 4, 3), 50, np.uint8), np.full((4, 4, 3), 200, np.uint8)
    d = distances(SetStats.of([dark]), SetStats.of([bright]))
    assert d["hist_w1"] == pytest.approx(150 / 255, abs=1e-6) and d["luma_gap"] == pytest.approx(150 / 255, abs=1e-6)
    assert d["saturation_gap"] == 0.0  # both grey
    red = np.zeros((4, 4, 3), np.uint8)
    red[..., 0] = 200
    assert distances(SetStats.of([red]), SetStats.of([bright]))["saturation_gap"] == pytest.approx(1.0)
    assert set(distances(SetStats.of([dark]), SetStats.of([dark])).values()) == {0.0}
    stripes = np.zeros((4, 4, 3), np.uint8)
    stripes[::2] = 255
    assert distances(SetStats.of([stripes]), SetStats.of([dark]))["contrast_gap"] == pytest.approx(0.5, abs=1e-3)


# --------------------------------------------------------------------------------------------------
# Translation
# --------------------------------------------------------------------------------------------------


def test_translate_folder_is_deterministic(tmp_path):
    torch.manual_seed(0)
    ckpt = tmp_path / "g.pth"
    torch.save(ResnetGenerator(8, 2).state_dict(), ckpt)
    src = tmp_path / "in"
    rng = np.random.default_rng(0)
    files = {"a/1.png": (64, 96, 3), "a/2.jpg": (64, 96, 3), "b/3.png": (48, 80, 3), "4.png": (64, 96, 3)}
    for rel, shape in files.items():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(src / rel), rng.integers(0, 256, shape, dtype=np.uint8))
    (src / "notes.txt").write_text("not an image")
    s1 = translate_folder(ckpt, src, tmp_path / "o1", batch_size=3)
    translate_folder(ckpt, src, tmp_path / "o2", batch_size=3)
    translate_folder(ckpt, src, tmp_path / "o3", batch_size=1)
    files = sorted(p.relative_to(tmp_path / "o1").as_posix() for p in (tmp_path / "o1").rglob("*") if p.is_file())
    assert files == ["4.png", "a/1.png", "a/2.jpg", "b/3.png"] and s1["images"] == 4
    for rel in files:
        assert (tmp_path / "o1" / rel).read_bytes() == (tmp_path / "o2" / rel).read_bytes(), rel
        assert read_rgb(tmp_path / "o1" / rel).shape == read_rgb(src / rel).shape
        # another batch size changes float summation order only: at most one intensity level
        if rel.endswith(".png"):
            diff = np.abs(read_rgb(tmp_path / "o1" / rel).astype(int) - read_rgb(tmp_path / "o3" / rel).astype(int))
            assert diff.max() <= 1, rel


def test_tensor_round_trip_is_exact():
    image = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    assert np.array_equal(to_uint8(to_tensor(image))[0], image)


# --------------------------------------------------------------------------------------------------
# Stages (typer), on the tiny synthetic nuScenes tree
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_frames(tiny_nuscenes) -> Path:
    """The session's tiny nuScenes extraction (default config; read-only)."""
    return tiny_nuscenes["frames"]


@pytest.mark.parametrize("command", [["gan", "train"], ["gan", "translate"], ["pairs"], ["gan"]])
def test_help(runner, command):
    from stages.cli import app

    result = runner.invoke(app, [*command, "--help"])
    assert result.exit_code == 0, result.output
    assert "--params" in result.output or command == ["gan"]


@pytest.mark.slow
def test_gan_stages_end_to_end(runner, tiny_frames, tmp_path):
    from pipeline.data.manifest import read_frames
    from pipeline.data.samples import frames_to_translate
    from stages.cli import app

    common = ["--params", str(PARAMS), *sum((["--set", s] for s in MICRO_SET), [])]
    model = tmp_path / "models" / "nuscenes-night"
    result = runner.invoke(app, ["gan", "train", "--dataset", "nuscenes", "--target", "night", "--frames",
                                 str(tiny_frames), "--out", str(model), "--metrics", str(tmp_path / "m.json"), *common])
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["heldout"]["before"]["luma_gap"] > 0 and metrics["parameters"]["G_A"] > 0

    out = tmp_path / "translated" / "nuscenes" / "night"
    args = ["gan", "translate", "--dataset", "nuscenes", "--target", "night", "--checkpoint",
            str(model / "latest_net_G_A.pth"), "--frames", str(tiny_frames), "--out", str(out), *common]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    df, _ = read_frames(tiny_frames / "frames.parquet")
    needed = frames_to_translate(df)
    assert len(needed) and all((out / rel).is_file() for rel in needed["image"])
    sizes = zip(needed["image"], needed["width"], needed["height"])
    assert all(read_rgb(out / r).shape == (h, w, 3) for r, w, h in sizes)
    record = json.loads((out / "translated.json").read_text())
    assert record["images"] == len(needed) and record["condition"] == "night"
    first = {rel: (out / rel).read_bytes() for rel in needed["image"]}
    assert runner.invoke(app, args).exit_code == 0
    assert all((out / rel).read_bytes() == b for rel, b in first.items())  # deterministic

    robotcar_rain = ["gan", "train", "--dataset", "robotcar", "--target", "rain", "--frames", str(tiny_frames),
                     "--out", str(tmp_path / "x"), *common]
    result = runner.invoke(app, robotcar_rain)
    assert result.exit_code != 0 and "no entry for robotcar:rain" in result.output

    folder = runner.invoke(app, ["gan", "translate", "--checkpoint", str(model / "latest_net_G_A.pth"), "--input",
                                 str(tiny_frames / "images"), "--output", str(tmp_path / "folder"), *common])
    assert folder.exit_code == 0, folder.output
    assert len(list((tmp_path / "folder").rglob("*.jpg"))) == len(list((tiny_frames / "images").rglob("*.jpg")))


def test_precomputed_source_copies_and_checks(runner, tiny_frames, tmp_path):
    from pipeline.data.manifest import read_frames
    from pipeline.data.samples import frames_to_translate
    from stages.cli import app

    df, _ = read_frames(tiny_frames / "frames.parquet")
    needed = frames_to_translate(df)
    pre = tmp_path / "pre"
    for rel in needed["image"][1:]:  # one missing at first
        dst = pre / "nuscenes" / "rain" / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        small = cv2.resize(cv2.imread(str(tiny_frames / rel)), (288, 160))  # another size: resized back
        cv2.imwrite(str(dst), small)
    common = ["--params", str(PARAMS), "--set", "translation.source=precomputed",
              "--set", f"translation.precomputed_dir={pre}"]
    args = ["gan", "translate", "--dataset", "nuscenes", "--target", "rain", "--frames", str(tiny_frames),
            "--out", str(tmp_path / "out"), *common]
    result = runner.invoke(app, args)
    assert result.exit_code == 1 and "1 of" in result.output and "missing" in result.output
    rel = needed["image"].iloc[0]
    (pre / "nuscenes" / "rain" / rel).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(pre / "nuscenes" / "rain" / rel), cv2.imread(str(tiny_frames / rel)))
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert read_rgb(tmp_path / "out" / rel).shape == read_rgb(tiny_frames / rel).shape
    train = runner.invoke(app, ["gan", "train", "--dataset", "nuscenes", "--target", "rain",
                                "--out", str(tmp_path / "m"), *common])
    assert train.exit_code == 0, train.output
    assert json.loads((tmp_path / "m" / "train.json").read_text())["source"] == "precomputed"


def test_domains_use_train_rows_and_hold_out_test_rows(tiny_frames):
    from pipeline.data.manifest import read_frames

    df, _ = read_frames(tiny_frames / "frames.parquet")
    dom = domains(df, tiny_frames, "rain")
    train = df[df["split"] == "train"]
    assert len(dom.a_train) == int((train["condition"] == "day-clear").sum())
    assert len(dom.b_train) == int((train["condition"] == "day-rain").sum())
    assert dom.a_test and dom.b_test and not set(dom.a_test) & set(dom.a_train)


def test_params_yaml_documents_the_true_defaults():
    from pipeline.config import load_params

    cfg = load_params(PARAMS).translation
    assert cfg.profiles["faithful"] == GanProfile()  # the yaml's faithful profile is the original CycleGAN
    assert sorted((s.dataset, s.target) for s in cfg.targets.values()) == [
        ("nuscenes", "night"), ("nuscenes", "rain"), ("robotcar", "night")]
    assert cfg.targets_of("robotcar") == ["night"]
