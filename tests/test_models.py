"""Depth / pose networks: Monodepth2 key layout and parameter counts (docs/reference/model.md), GCPA and PGM+PIM
behaviour, initialisation, and the safe checkpoint loaders."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from pipeline.config import ModelConfig, PoseConfig
from pipeline.models.checkpoint import CheckpointError, load_checkpoint, load_monodepth2_weights, load_state
from pipeline.models.depth_decoder import DepthDecoder
from pipeline.models.depth_net import DepthNet
from pipeline.models.encoder import ResnetEncoder, encoder_channels
from pipeline.models.gcpa import GCPA, LayerNorm2d, count
from pipeline.models.pose import PoseDecoder, PoseNet
from pipeline.models.promptir import PGMPIM
from pipeline.models.resnet import build_resnet

KEYS = Path(__file__).resolve().parent / "fixtures" / "keys"
SMALL = (64, 128)  # H, W: multiples of 32, 2x4 at the deepest level

torch.set_num_threads(2)


def _keys(module: torch.nn.Module) -> list[list]:
    return [[k, list(v.shape)] for k, v in module.state_dict().items()]


def _fixture(name: str) -> list[list]:
    return json.loads((KEYS / f"monodepth2_{name}.json").read_text())


def _image(b: int = 1, seed: int = 0) -> torch.Tensor:
    return torch.rand(b, 3, *SMALL, generator=torch.Generator().manual_seed(seed))


# --------------------------------------------------------------------------------------------------
# Key layout and parameter counts (docs/reference/model.md §1, §5)
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("layers", [18, 50])
def test_encoder_keys_match_monodepth2(layers):
    assert _keys(ResnetEncoder(layers)) == _fixture(f"encoder_r{layers}")
    assert _keys(ResnetEncoder(layers, num_input_images=2)) == _fixture(f"pose_encoder_r{layers}")


@pytest.mark.parametrize("layers", [18, 50])
def test_depth_decoder_keys_match_monodepth2(layers):
    baseline = DepthDecoder(encoder_channels(layers), ModelConfig(gcpa=False))
    assert _keys(baseline) == _fixture(f"depth_decoder_r{layers}")
    prompted = DepthDecoder(encoder_channels(layers), ModelConfig())
    assert [kv for kv in _keys(prompted) if not kv[0].startswith("prompt.")] == _fixture(f"depth_decoder_r{layers}")


@pytest.mark.parametrize("layers, fixture", [(18, "pose_decoder"), (50, "pose_decoder_r50")])
def test_pose_decoder_keys_match_monodepth2(layers, fixture):
    assert _keys(PoseDecoder(encoder_channels(layers), 0.01, True)) == _fixture(fixture)


def test_parameter_counts_match_models_md():
    assert count(build_resnet(18)) == 11_689_512
    assert count(build_resnet(50)) == 25_557_032
    assert count(ResnetEncoder(18, num_input_images=2)) == 11_698_920
    assert count(DepthDecoder(encoder_channels(18), ModelConfig(gcpa=False))) == 3_152_724
    assert count(DepthDecoder(encoder_channels(50), ModelConfig(gcpa=False))) == 9_014_100
    assert count(PoseDecoder(encoder_channels(18), 0.01, True)) == 1_314_572
    assert count(PoseDecoder(encoder_channels(50), 0.01, True)) == 1_707_788


def test_prompt_module_counts_match_models_md():
    gcpa = GCPA(256, ModelConfig())
    assert count(gcpa) == 1_102_296
    assert gcpa.parameter_breakdown() == {
        "prompts": 163_840, "cgpb": 133_376, "q": 67_840, "kv": 135_680,
        "out_proj": 65_536, "norms": 1_536, "temperature": 8, "gdfn": 534_480,
    }  # fmt: skip
    assert count(GCPA(256, ModelConfig(num_prompts=3))) == 1_036_760
    assert count(GCPA(256, ModelConfig(cgpb=False))) == 968_920 == 1_102_296 - 133_376
    assert count(PGMPIM(256, ModelConfig())) == 1_699_555
    decoder = DepthDecoder(encoder_channels(18), ModelConfig())
    assert count(decoder) == 3_152_724 + 1_102_296


# --------------------------------------------------------------------------------------------------
# Forward behaviour
# --------------------------------------------------------------------------------------------------


def test_layernorm2d_normalises_over_channels_in_4d_and_5d():
    ln = LayerNorm2d(6)
    x = torch.randn(2, 6, 3, 4)
    ref = F.layer_norm(x.permute(0, 2, 3, 1), (6,), eps=1e-5).permute(0, 3, 1, 2)
    torch.testing.assert_close(ln(x), ref)
    x5 = torch.randn(2, 6, 3, 4, 5)
    ref5 = F.layer_norm(x5.permute(0, 2, 3, 4, 1), (6,), eps=1e-5).permute(0, 4, 1, 2, 3)
    torch.testing.assert_close(ln(x5), ref5)


def test_depth_net_outputs_four_scales_in_unit_range():
    net = DepthNet(ModelConfig())
    out = net(_image(2))
    assert sorted(out) == [0, 1, 2, 3]
    for s, disp in out.items():
        assert disp.shape == (2, 1, SMALL[0] // 2**s, SMALL[1] // 2**s)
        assert 0 < disp.min() and disp.max() < 1
    with pytest.raises(ValueError, match="multiples of 32"):
        net(torch.rand(1, 3, 60, 128))


def test_gcpa_any_size_and_prompts_get_gradients():
    cfg = ModelConfig(num_prompts=3, prompt_size=(4, 8), heads=4)
    gcpa = GCPA(32, cfg)
    for size in [(4, 8), (3, 5), (8, 16)]:
        x = torch.randn(2, 32, *size)
        assert gcpa(x).shape == x.shape
    gcpa(torch.randn(2, 32, 3, 5)).sum().backward()
    grad = gcpa.prompt_parameter().grad
    assert grad is not None and grad.abs().sum() > 0
    assert gcpa.prompt_parameter().shape == (1, 32, 3, 4, 8)


def test_gcpa_without_cgpb_and_pgm_pim_run_in_the_depth_net():
    for cfg in (ModelConfig(cgpb=False), ModelConfig(prompt="pgm_pim")):
        net = DepthNet(cfg)
        assert net(_image())[0].shape == (1, 1, *SMALL)
    assert DepthNet(ModelConfig(cgpb=False)).decoder.prompt.cgpb is None
    assert isinstance(DepthNet(ModelConfig(prompt="pgm_pim")).decoder.prompt, PGMPIM)
    assert DepthNet(ModelConfig(gcpa=False)).decoder.prompt is None


@pytest.mark.parametrize("target", [10.0, 30.0])
def test_init_depth_m_sets_the_untrained_depth(target):
    torch.manual_seed(0)
    net = DepthNet(ModelConfig(init_depth_m=target)).eval()
    with torch.no_grad():
        out = net(_image())
    for disp in out.values():
        depth = 1.0 / (1 / 100 + (1 / 0.1 - 1 / 100) * disp)  # disp_to_depth with min 0.1, max 100
        assert depth.median().item() == pytest.approx(target, rel=0.1)
        assert depth.min() > 0.7 * target and depth.max() < 1.4 * target


def test_pose_identity_init_is_almost_but_not_exactly_identity():
    torch.manual_seed(0)
    axisangle, translation = PoseNet(PoseConfig())(_image(2, 1), _image(2, 2))
    assert axisangle.shape == translation.shape == (2, 3)
    small = translation.abs().max().item()
    assert 0 < small < 1e-4 and axisangle.abs().max().item() < 1e-4
    torch.manual_seed(0)
    _, default = PoseNet(PoseConfig(identity_init=False))(_image(2, 1), _image(2, 2))
    assert default.abs().max().item() > 100 * small


# --------------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------------


def _save_monodepth2_folder(folder: Path, depth: DepthNet, pose: PoseNet) -> None:
    folder.mkdir()
    encoder_state = depth.encoder.state_dict()
    encoder_state.update(height=SMALL[0], width=SMALL[1], use_stereo=False)
    torch.save(encoder_state, folder / "encoder.pth")
    torch.save(depth.decoder.state_dict(), folder / "depth.pth")
    torch.save(pose.encoder.state_dict(), folder / "pose_encoder.pth")
    torch.save(pose.decoder.state_dict(), folder / "pose.pth")


def test_monodepth2_folder_loads_into_the_prompted_net(tmp_path):
    torch.manual_seed(1)
    src_depth, src_pose = DepthNet(ModelConfig(gcpa=False)).eval(), PoseNet(PoseConfig(identity_init=False)).eval()
    _save_monodepth2_folder(tmp_path / "weights_19", src_depth, src_pose)
    torch.manual_seed(2)
    depth, pose = DepthNet(ModelConfig()).eval(), PoseNet(PoseConfig()).eval()
    info = load_monodepth2_weights(tmp_path / "weights_19", depth, pose)
    assert (info["height"], info["width"], info["use_stereo"]) == (SMALL[0], SMALL[1], False)
    assert info["loaded"] == ["encoder.pth", "depth.pth", "pose_encoder.pth", "pose.pth"]
    assert info["prompt_initialised"] and all(k.startswith("prompt.") for k in info["prompt_initialised"])
    image, other = _image(1, 3), _image(1, 4)
    with torch.no_grad():
        expected = src_depth(image)
        depth.decoder.prompt = None  # without the (new, untrained) prompt module it is the Monodepth2 net
        got = depth(image)
        for s in expected:
            torch.testing.assert_close(got[s], expected[s])
        for a, b in zip(pose(other, image), src_pose(other, image)):
            torch.testing.assert_close(a, b)
    baseline = DepthNet(ModelConfig(gcpa=False)).eval()
    load_monodepth2_weights(tmp_path / "weights_19", baseline)
    with torch.no_grad():
        torch.testing.assert_close(baseline(image)[0], expected[0])


def test_imagenet_weights_load_and_repeat_conv1(tmp_path):
    resnet = build_resnet(18)
    path = tmp_path / "resnet18-imagenet.pth"
    torch.save(resnet.state_dict(), path)
    w = resnet.conv1.weight.detach()
    single = ResnetEncoder(18, pretrained=str(path))
    assert torch.equal(single.encoder.conv1.weight, w)
    assert torch.equal(single.encoder.layer4[1].bn2.running_var, resnet.layer4[1].bn2.running_var)
    pose = PoseNet(PoseConfig(pretrained=str(path)))
    torch.testing.assert_close(pose.encoder.encoder.conv1.weight, torch.cat([w, w], 1) / 2)
    assert torch.equal(pose.encoder.encoder.fc.weight, resnet.fc.weight)
    with pytest.raises(CheckpointError, match="shape mismatches"):
        ResnetEncoder(50, pretrained=str(path))


class _Exploit:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"echo pwned > {self.marker}",))


@pytest.mark.parametrize("writer", ["torch", "pickle"])
def test_load_checkpoint_refuses_code_in_a_pickle(tmp_path, writer):
    marker, path = tmp_path / "marker", tmp_path / "evil.pth"
    if writer == "torch":
        torch.save({"encoder.conv1.weight": torch.zeros(1), "x": _Exploit(marker)}, path)
    else:  # protocol 2 (torch's own), so the refusal is about the global and not an opcode
        path.write_bytes(pickle.dumps({"x": _Exploit(marker)}, protocol=2))
    assert not marker.exists()
    with pytest.raises(CheckpointError, match="untrusted") as e:
        load_checkpoint(path)
    assert str(path) in str(e.value) and "system" in str(e.value)
    assert not marker.exists()


def test_load_checkpoint_names_a_truncated_or_missing_file(tmp_path):
    good = tmp_path / "good.pth"
    torch.save(PoseDecoder(encoder_channels(18), 0.01, True).state_dict(), good)
    torn = tmp_path / "torn.pth"
    torn.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="truncated") as e:
        load_checkpoint(torn)
    assert str(torn) in str(e.value)
    with pytest.raises(CheckpointError, match="no checkpoint file"):
        load_checkpoint(tmp_path / "absent.pth")
    with pytest.raises(CheckpointError, match="encoder.pth: no checkpoint file"):
        load_monodepth2_weights(tmp_path, DepthNet(ModelConfig(gcpa=False)))
    assert set(load_checkpoint(good)) == {f"net.{i}.{p}" for i in range(4) for p in ("weight", "bias")}


def test_load_state_lists_missing_unexpected_and_shape_mismatches():
    decoder = PoseDecoder(encoder_channels(18), 0.01, True)
    state = decoder.state_dict()
    state.pop("net.3.bias")
    state["net.9.weight"] = torch.zeros(1)
    state["net.0.weight"] = torch.zeros(256, 2048, 1, 1)
    with pytest.raises(CheckpointError) as e:
        load_state(decoder, state, "pose.pth")
    msg = str(e.value)
    assert "pose.pth" in msg and "net.3.bias" in msg and "net.9.weight" in msg and "[256, 2048, 1, 1]" in msg
    state = decoder.state_dict()
    state.pop("net.3.bias")
    assert load_state(decoder, state, "x", ignore_missing_prefixes=("net.3.",)) == ["net.3.bias"]


def test_summary_stage_prints_the_counts(runner, tmp_path):
    import typer

    from stages.summary import summary

    app = typer.Typer()
    app.command()(summary)
    app.command("noop")(lambda: None)  # two commands, so `summary` is a subcommand as in the real CLI
    params = Path(__file__).resolve().parents[1] / "params.yaml"
    result = runner.invoke(app, ["summary", "--params", str(params), "--set", "model.cgpb=false"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["decoder"] == 3_152_724 and data["prompt_module"] == 968_920
    assert data["prompt_breakdown"]["cgpb"] == 0
    assert data["encoder_without_fc"] == 11_176_512


def test_channels_last_conversion_works_with_the_gcpa_module():
    """Plain net.to(memory_format=channels_last) raises on GCPA's 5-D Conv3d weights (the CUDA bf16 path)."""
    import pytest as _pytest

    from pipeline.config import ModelConfig
    from pipeline.models.depth_net import DepthNet, to_channels_last

    net = DepthNet(ModelConfig())
    with _pytest.raises(RuntimeError):
        DepthNet(ModelConfig()).to(memory_format=torch.channels_last)
    x = torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        before = net(x)[0]
        to_channels_last(net)
        after = net(x.contiguous(memory_format=torch.channels_last))[0]
    conv = next(m for m in net.modules() if isinstance(m, torch.nn.Conv2d))
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    assert torch.allclose(before, after, atol=1e-5)
