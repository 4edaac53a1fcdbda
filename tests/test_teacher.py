"""The L_sd teacher (pipeline/train/teacher.py): a frozen copy that follows the student as a moving average."""

from __future__ import annotations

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
