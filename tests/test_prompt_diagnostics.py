"""Known answers of the GCPA prompt diagnostics (pipeline.models.prompt_diagnostics, evaluation/prompt_eval.py).

A GCPA module with identity projections, one head and 1x1 prompts makes the selection weights a known vector:
``softmax(s cos(F, P_n))`` with the cosines fixed by hand; equal prompts give the uniform mix, a large scale
the one-hot limit. Observing changes nothing the net computes (bit-identical outputs, loss and gradients), nets
without GCPA log nothing, and the day-vs-night mix distance is 0 for the same mixes and the hand-computed total
variation for two known ones.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from pipeline.config import EvalConfig, LossConfig, ModelConfig
from pipeline.evaluation import testset
from pipeline.evaluation.evaluate import predict_test_set
from pipeline.evaluation.prompt_eval import PromptEvaluation, mix_distance, resampled_mixes
from pipeline.evaluation.report import _prompt_tables
from pipeline.evaluation.tables import depth_table
from pipeline.evaluation.testset import EvalFrame
from pipeline.models.depth_net import DepthNet
from pipeline.models.gcpa import GCPA
from pipeline.models.prompt_diagnostics import (
    ElementMoments,
    PromptForward,
    batch_figures,
    recording,
    step_logs,
    total_variation,
)
from pipeline.train.step import DIAGNOSTIC_GROUPS, training_losses

C = 4
#: the hand-set prompts P_n (channel vectors, zero mean so LayerNorm keeps their direction)
PROMPTS = ((1.0, -1.0, 0.0, 0.0), (-1.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, -1.0))
#: two features: the first points along P_0 (cosines 1, -1, 0), the second along P_2 (cosines 0, 0, 1)
FEATURES = ((1.0, -1.0, 0.0, 0.0), (0.0, 0.0, 3.0, -3.0))
COSINES = ((1.0, -1.0, 0.0), (0.0, 0.0, 1.0))


def _identity_(conv: torch.nn.Module) -> None:
    """Set a 1x1 / depth-wise conv to the identity (centre tap 1; an out-channel c reads in-channel c mod C_in)."""
    with torch.no_grad():
        w = conv.weight
        w.zero_()
        centre = tuple(s // 2 for s in w.shape[2:])
        for o in range(w.shape[0]):
            w[(o, o % w.shape[1], *centre)] = 1.0


def hand_set_gcpa(scale: float, prompts=PROMPTS) -> GCPA:
    """GCPA with q = LN(F), key_n = LN(P_n), value_n = LN(P_n), one head, 1x1 prompts, no CGPB."""
    module = GCPA(C, ModelConfig(heads=1, num_prompts=len(prompts), prompt_size=(1, 1), cgpb=False))
    for conv in (*module.to_q, *module.to_kv):
        _identity_(conv)
    with torch.no_grad():
        module.prompts.copy_(torch.tensor(prompts).T.reshape(1, C, len(prompts), 1, 1))
        module.temperature.fill_(scale)
    return module


def _features() -> torch.Tensor:
    return torch.tensor(FEATURES).reshape(len(FEATURES), C, 1, 1)


def _softmax(logits) -> np.ndarray:
    e = np.exp(np.asarray(logits, dtype=np.float64))
    return e / e.sum(-1, keepdims=True)


def test_hand_set_prompts_give_the_known_softmax_weights_and_figures():
    module = hand_set_gcpa(scale=1.0)
    with recording(module) as recorder:
        module(_features())
    forward = recorder.take()[0]
    expected = _softmax(np.array(COSINES))  # (B, N) = softmax(1 * cos)
    assert forward.weights.shape == (2, 1, 3)
    np.testing.assert_allclose(forward.weights[:, 0].numpy(), expected, atol=1e-5)
    figures = batch_figures(forward)
    entropy = -(expected * np.log(expected)).sum(-1).mean()
    assert figures["entropy"] == pytest.approx(entropy, abs=1e-5)
    assert figures["entropy_max"] == pytest.approx(math.log(3))
    assert figures["top_weight"] == pytest.approx(expected.max(-1).mean(), abs=1e-5)
    assert figures["logit_range"] == pytest.approx((2.0 + 1.0) / 2, abs=1e-4)  # ranges 2 and 1 of the two images
    assert figures["cosine_range"] == pytest.approx(1.5, abs=1e-4)
    assert figures["scale"] == figures["scale_min"] == figures["scale_max"] == 1.0
    assert figures["weights_std"] == pytest.approx(np.abs(expected[0] - expected[1]).mean() / 2, abs=1e-5)


def test_equal_prompts_give_the_uniform_mix_and_a_large_scale_the_one_hot_limit():
    same = hand_set_gcpa(scale=1.0, prompts=(PROMPTS[0],) * 3)
    with recording(same) as recorder:
        same(_features())
    uniform = batch_figures(recorder.take()[0])
    assert uniform["entropy"] == pytest.approx(math.log(3), abs=1e-6)
    assert uniform["top_weight"] == pytest.approx(1 / 3, abs=1e-6) and uniform["logit_range"] < 1e-5
    assert uniform["weights_std"] < 1e-6 and uniform["path_std_to_path_abs"] < 1e-5  # a constant bias
    sharp = hand_set_gcpa(scale=50.0)
    with recording(sharp) as recorder:
        sharp(_features())
    forward = recorder.take()[0]
    np.testing.assert_allclose(forward.weights[:, 0].numpy(), [[1, 0, 0], [0, 0, 1]], atol=1e-10)
    figures = batch_figures(forward)
    assert figures["top_weight"] > 1 - 1e-10 and figures["entropy"] < 1e-9 and figures["scale"] == 50.0
    steeper = hand_set_gcpa(scale=10.0)  # the logits scale with s, the cosines do not
    with recording(steeper) as recorder:
        steeper(_features())
    figures = batch_figures(recorder.take()[0])
    assert figures["logit_range"] == pytest.approx(15.0, abs=1e-3)
    assert figures["cosine_range"] == pytest.approx(1.5, abs=1e-4)


def test_the_path_figures_are_the_moments_of_the_prompt_path_and_feature():
    module = hand_set_gcpa(scale=1.0)
    feature = _features()
    with recording(module) as recorder:
        module(feature)
    forward = recorder.take()[0]
    values = torch.tensor(PROMPTS) / torch.tensor(PROMPTS).std(1, unbiased=False)[:, None]  # LN(P_n)
    path = module.project_out((forward.weights[:, 0] @ values).reshape(2, C, 1, 1))
    torch.testing.assert_close(forward.path, path.detach(), atol=1e-4, rtol=1e-4)  # LN(P_n) mixed, projected
    figures = batch_figures(forward)
    assert figures["feature_abs"] == pytest.approx(float(feature.abs().mean()))
    assert figures["feature_std"] == pytest.approx(float(feature.std(0, unbiased=False).mean()))
    assert figures["path_std_to_feature_std"] == pytest.approx(figures["path_std"] / figures["feature_std"])
    moments = ElementMoments()
    for b in range(2):  # streaming over single images = the batch figures
        moments.add(forward.path[b:b + 1])
    assert moments.std() == pytest.approx(figures["path_std"], rel=1e-9)
    assert moments.mean_abs() == pytest.approx(figures["path_abs"], rel=1e-9)


def _image(b: int = 2, seed: int = 0) -> torch.Tensor:
    return torch.rand(b, 3, 64, 64, generator=torch.Generator().manual_seed(seed))


def test_recording_leaves_the_outputs_bit_identical_and_cleans_up():
    torch.manual_seed(0)
    net = DepthNet(ModelConfig()).train()
    images = _image()
    plain = net(images)
    with recording(net) as recorder:
        observed = net(images)
    assert all(torch.equal(plain[s], observed[s]) for s in plain)
    assert len(recorder.take()) == 1
    module = next(m for m in net.modules() if isinstance(m, GCPA))
    assert module.observer is None  # nothing kept outside the block
    with recording(net, enabled=False) as none:
        assert none is None and module.observer is None


@pytest.mark.parametrize("model", [dict(gcpa=False), dict(prompt="pgm_pim")])
def test_nets_without_gcpa_record_nothing(model):
    net = DepthNet(ModelConfig(**model))
    with recording(net) as recorder:
        net(_image())
    assert recorder is None and step_logs(recorder) == {}


#: one output scale keeps the training step fast
STEP_MODEL = ModelConfig(scales=(0,))


def _batch(b: int = 2) -> dict:
    """A training batch of random 64x64 frames: identity poses, a pinhole K, all samples translated."""
    k = torch.tensor([[32.0, 0, 32, 0], [0, 32.0, 32, 0], [0, 0, 1, 0], [0, 0, 0, 1]]).expand(b, 4, 4)
    easy = torch.rand(b, 3, 3, 64, 64, generator=torch.Generator().manual_seed(1))
    return {"easy": easy, "easy_aug": easy.clone(), "hard": easy[:, 0] * 0.5, "translated": torch.ones(b, dtype=bool),
            "K": k.clone(), "inv_K": torch.linalg.inv(k), "T_world_cam": torch.eye(4).expand(b, 3, 4, 4).clone()}


def _losses(net, batch, diagnose: bool):
    net.zero_grad(set_to_none=True)
    out = training_losses(batch, net, None, STEP_MODEL, LossConfig(), "gt", torch.Generator().manual_seed(0),
                          diagnose=diagnose)
    out.loss.backward()
    return out, [p.grad.clone() for p in net.parameters() if p.grad is not None]


def test_a_diagnosed_step_has_the_same_loss_and_gradients_and_logs_the_prompt_group():
    torch.manual_seed(0)
    net = DepthNet(STEP_MODEL).train()
    batch = _batch()
    plain, plain_grads = _losses(net, batch, diagnose=False)
    seen, seen_grads = _losses(net, batch, diagnose=True)
    assert torch.equal(plain.loss, seen.loss) and all(torch.equal(a, b) for a, b in zip(plain_grads, seen_grads))
    prompt = {k: v for k, v in seen.logs.items() if k.startswith("prompt/")}
    assert {k: v for k, v in seen.logs.items() if k not in prompt} == plain.logs
    assert "prompt" in DIAGNOSTIC_GROUPS and not any(k.startswith("prompt/") for k in plain.logs)
    assert prompt["prompt/entropy_max"] == pytest.approx(math.log(5)) and prompt["prompt/scale"] == 1.0
    assert 0 < prompt["prompt/entropy"] <= math.log(5) and 0.2 <= prompt["prompt/top_weight"] < 1
    assert {"prompt/path_std", "prompt/feature_std", "prompt/path_std_to_feature_std"} <= set(prompt)


def _forward(weights, path_scale: float = 1.0) -> PromptForward:
    """A hand-made forward: weights (B, k, N), a prompt path proportional to the first weight."""
    w = torch.tensor(weights, dtype=torch.float32)
    b = w.shape[0]
    path = (w[:, 0, :1] * path_scale).reshape(b, 1, 1, 1).expand(b, 2, 1, 1).clone()
    return PromptForward(w, torch.ones(b, 2, 1, 1), path, torch.ones(w.shape[1]))


class _Replay:
    """Stands in for a recorder: hands out prepared forwards, one per take()."""

    def __init__(self, forwards):
        self.forwards = list(forwards)

    def take(self):
        return [self.forwards.pop(0)]


DAY_MIX, NIGHT_MIX = [0.6, 0.3, 0.1], [0.2, 0.3, 0.5]  # total variation 0.5 * (0.4 + 0 + 0.4) = 0.4


def _evaluation(day, night, frames_per_condition: int = 10) -> tuple[PromptEvaluation, dict]:
    ids = [f"{c}{i}" for c in ("d", "n") for i in range(frames_per_condition)]
    conditions = ["day"] * frames_per_condition + ["night"] * frames_per_condition
    weights = [[day]] * frames_per_condition + [[night]] * frames_per_condition
    prompts = PromptEvaluation(_Replay([_forward(weights[:4]), _forward(weights[4:])]), ("day", "night"))
    prompts.add_batch(ids[:4], conditions[:4])
    prompts.add_batch(ids[4:], conditions[4:])  # a batch holding both conditions is split by condition
    clusters = {f: f[0] + str(int(f[1:]) // 2) for f in ids}  # pairs of frames
    return prompts, clusters


def test_the_mix_distance_is_zero_for_the_same_mix_and_the_total_variation_of_two_known_ones():
    cfg = EvalConfig(bootstrap_resamples=200)
    same, clusters = _evaluation(DAY_MIX, DAY_MIX)
    block = same.summary(cfg, clusters)
    assert block["reference"] == "day" and block["conditions"]["night"]["images"] == 10
    assert block["mix_distance"]["night"]["total_variation"] == 0.0
    assert block["mix_distance"]["night"]["p_value"] == 1.0  # every shuffle reaches 0
    differ, clusters = _evaluation(DAY_MIX, NIGHT_MIX)
    block = differ.summary(cfg, clusters)
    night = block["mix_distance"]["night"]
    assert night["total_variation"] == pytest.approx(0.4, abs=1e-6)
    assert night["ci"] == pytest.approx([0.4, 0.4], abs=1e-6)  # constant within each condition
    # 5 + 5 clusters: 2 of the C(10, 5) = 252 reassignments reproduce the observed split
    assert night["clusters"] == [5, 5] and night["null_high"] < 0.4 and night["p_value"] < 0.05
    assert night["p_min"] == pytest.approx(2 / 252)
    assert block["conditions"]["day"]["mean_weights"] == pytest.approx(DAY_MIX, abs=1e-6)
    assert block["conditions"]["day"]["weights_std"] == pytest.approx(0.0, abs=1e-7)
    assert block["conditions"]["night"]["path_abs"] == pytest.approx(0.2, abs=1e-6)
    assert total_variation(DAY_MIX, NIGHT_MIX) == pytest.approx(0.4)


def test_resampled_mixes_are_joint_draws_and_images_without_labels_are_their_own_clusters():
    rng = np.random.default_rng(0)
    weights = rng.dirichlet([1, 1, 1], size=(20, 2))  # (images, heads, prompts)
    labels = [str(i // 4) for i in range(20)]
    resampled = resampled_mixes(weights, labels, 300, seed=3)
    np.testing.assert_allclose(resampled.sum(-1), 1.0, atol=1e-12)  # each resample is one draw of clusters
    prompts, clusters = _evaluation(DAY_MIX, NIGHT_MIX)
    by_image = mix_distance(prompts.groups["day"], prompts.groups["night"], EvalConfig(bootstrap_resamples=200),
                            None, "night")
    assert by_image["clusters"] == [10, 10] and by_image["total_variation"] == pytest.approx(0.4, abs=1e-6)


def test_predict_test_set_feeds_each_batch_to_the_prompt_evaluation(tmp_path):
    torch.manual_seed(0)
    net = DepthNet(ModelConfig()).eval()
    frames = []
    for i, condition in enumerate(("day", "night", "day", "night", "night")):
        image = tmp_path / f"{i}.png"
        cv2.imwrite(str(image), (np.random.default_rng(i).random((64, 64, 3)) * 255).astype(np.uint8))
        frames.append(EvalFrame(str(i), condition, image, image))
    test_set = testset.TestSet("robotcar", tuple(frames), ("day", "night"), (64, 64), (64, 64), None, None, {})
    meta = {"size": [64, 64], "min_depth": 0.1, "max_depth": 100.0}
    plain = list(predict_test_set(net, meta, test_set, "disparity_bilinear", 2))
    with recording(net) as recorder:
        prompts = PromptEvaluation(recorder, test_set.conditions)
        seen = list(predict_test_set(net, meta, test_set, "disparity_bilinear", 2, prompts))
    assert all(a[0] == b[0] and np.array_equal(a[1], b[1]) for a, b in zip(plain, seen))
    block = prompts.summary(EvalConfig(bootstrap_resamples=50))
    assert prompts.groups["night"].frame_ids == ["1", "3", "4"] and block["resampled"] == "images"
    assert block["conditions"]["day"]["images"] == 2 and set(block["mix_distance"]) == {"night"}
    lines = "\n".join(_prompt_tables(SimpleNamespace(prompt=block, intervals={"confidence": 0.95})))
    assert "## Prompt selection (GCPA" in lines and "Mix distance to Day" in lines and "Smallest possible p" in lines


def test_show_metrics_names_the_baseline_decoder_instead_of_none():
    doc = {"day": {"60m": {"abs_rel": 0.1}}, "model": {"prompt_module": None, "steps": 3},
           "prompt": {"conditions": {"day": {"entropy": 1.6}}}}
    table = depth_table("robotcar", doc)
    assert "prompt_module none (baseline decoder)" in table and "None" not in table
    assert not any(line.startswith("prompt") for line in table.splitlines())  # not read as a condition
