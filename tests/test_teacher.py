"""The L_sd teacher (pipeline/train/teacher.py): a frozen copy that follows the student as a moving average."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from pipeline.train.teacher import make_teacher, update_teacher


def _net() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Conv2d(3, 4, 3), nn.BatchNorm2d(4), nn.ReLU(), nn.Conv2d(4, 1, 1))


def test_teacher_starts_equal_frozen_and_in_train_mode():
    student = _net()
    teacher = make_teacher(student)
    assert teacher.training
    assert all(not p.requires_grad for p in teacher.parameters())
    assert all(p.requires_grad for p in student.parameters())
    for t, s in zip(teacher.state_dict().values(), student.state_dict().values()):
        assert torch.equal(t, s)
    x = torch.rand(2, 3, 8, 8)
    teacher.eval(), student.eval()
    assert torch.equal(teacher(x), student(x))


def test_teacher_update_is_the_moving_average_hand_computed():
    student = _net()
    teacher = make_teacher(student)
    before = {k: v.clone() for k, v in teacher.state_dict().items()}
    with torch.no_grad():
        for p in student.parameters():
            p.add_(1.0)
    student.train()(torch.rand(4, 3, 8, 8))  # moves the BatchNorm running stats and its step counter
    update_teacher(teacher, student, decay=0.75)
    after, new = teacher.state_dict(), student.state_dict()
    for k, v in after.items():
        if v.is_floating_point():
            assert torch.allclose(v, 0.75 * before[k] + 0.25 * new[k], atol=1e-6), k
        else:
            assert torch.equal(v, new[k]), k  # num_batches_tracked copied
    # the teacher does not follow the student in one step, and converges to it when the student stops
    assert not torch.allclose(after["0.weight"], new["0.weight"])
    for _ in range(200):
        update_teacher(teacher, student, decay=0.75)
    assert torch.allclose(teacher.state_dict()["0.weight"], new["0.weight"], atol=1e-6)


def _random_batch(b: int = 2, h: int = 64, w: int = 96) -> dict:
    """A batch in the layout the training step reads: two translated samples, a forward motion of 0.5 m."""
    g = torch.Generator().manual_seed(3)
    easy = torch.rand(b, 3, 3, h, w, generator=g)
    k = torch.eye(4).repeat(b, 1, 1)
    k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2] = 0.6 * w, 0.6 * w, w / 2, h / 2
    poses = torch.eye(4).repeat(b, 3, 1, 1)
    poses[:, 1, 2, 3], poses[:, 2, 2, 3] = -0.5, 0.5
    return {"easy": easy, "easy_aug": easy.clone(), "hard": torch.rand(b, 3, h, w, generator=g),
            "translated": torch.ones(b, dtype=torch.bool), "T_world_cam": poses, "K": k, "inv_K": torch.linalg.inv(k)}


def _batchnorm_state(net: nn.Module) -> dict:
    return {k: v.clone() for k, v in net.state_dict().items() if "running_" in k or "num_batches_tracked" in k}


def _state_after_one_step(sd_weight: float, teacher_kind: str, easy_batchnorm: str) -> tuple[dict, dict | None]:
    from pipeline.config import LossConfig, ModelConfig
    from pipeline.models.depth_net import DepthNet
    from pipeline.train.step import training_losses

    torch.manual_seed(0)
    model_cfg = ModelConfig(gcpa=False)
    depth = DepthNet(model_cfg).train()
    teacher = make_teacher(depth) if teacher_kind == "ema" else None
    loss_cfg = LossConfig(sd_weight=sd_weight, sd_teacher=teacher_kind, sd_easy_batchnorm=easy_batchnorm)
    out = training_losses(_random_batch(), depth, None, model_cfg, loss_cfg, "gt", easy_net=teacher or depth)
    out.loss.backward()
    return _batchnorm_state(depth), (_batchnorm_state(teacher) if teacher is not None else None)


@pytest.mark.parametrize("teacher_kind", ["self", "ema"])
def test_the_easy_pass_leaves_every_batchnorm_statistic_as_a_step_without_l_sd(teacher_kind):
    """With the default ``sd_easy_batchnorm: batch`` the running means, variances and batch counters after a step
    with L_sd equal those after the same step without it (student and EMA teacher); with ``update`` they do not."""
    without, teacher_before = _state_after_one_step(0.0, teacher_kind, "batch")
    with_sd, teacher_after = _state_after_one_step(4.0, teacher_kind, "batch")
    assert without.keys() == with_sd.keys() and len(without) > 10
    for k in without:
        assert torch.equal(without[k], with_sd[k]), k
    if teacher_kind == "ema":
        for k in teacher_before:
            assert torch.equal(teacher_before[k], teacher_after[k]), k
    old, old_teacher = _state_after_one_step(4.0, teacher_kind, "update")
    moved = old_teacher if teacher_kind == "ema" else old
    reference = teacher_before if teacher_kind == "ema" else without
    counters = [k for k in reference if k.endswith("num_batches_tracked")]
    assert all(int(moved[k]) == int(reference[k]) + 1 for k in counters)
    assert any(not torch.equal(moved[k], reference[k]) for k in reference if k.endswith("running_mean"))


def test_batch_statistics_only_normalises_with_the_batch_and_restores_tracking():
    from pipeline.train.teacher import batch_statistics_only

    net = _net().train()
    x = torch.rand(4, 3, 8, 8) * 3 + 1
    reference = net(x)  # a plain train-mode pass: batch statistics, and the running ones move
    before = _batchnorm_state(net)
    with torch.no_grad(), batch_statistics_only(net):
        out = net(x)
    assert torch.allclose(out, reference, atol=1e-6)  # the same batch normalisation
    for k, v in _batchnorm_state(net).items():
        assert torch.equal(v, before[k]), k
    assert all(m.track_running_stats for m in net.modules() if isinstance(m, nn.BatchNorm2d))
