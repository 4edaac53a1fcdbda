"""The network the easy branch of L_sd runs with (paper §3.2.2, Eq. 9).

``loss.sd_teacher: self`` (the paper): the depth network itself, under ``torch.no_grad``. Its target then
moves with every step taken to approach it: for a linear head ``f(x) = w.x`` and the loss
``(w.h - sg(w.e))^2``, one gradient step changes the gap ``g = w.(h - e)`` by ``-2 lr g h.(h - e)``, which
*grows* the gap whenever ``h.e > |h|^2`` (the hard view's features weaker than the easy view's, as a
translated night image's are). Photometric anchoring holds it with the dataset's poses; with learned poses
the depth scale is free and the two branches chase each other to a bound of the depth range
(reports/bench_selfsup.md).

``loss.sd_teacher: ema``: a copy of the depth network whose weights (and BatchNorm buffers) follow the
trained ones as an exponential moving average with ``loss.sd_teacher_decay`` (mean teacher, Tarvainen &
Valpola 2017): the target no longer jumps with the step that approaches it. In the linear example the
teacher still catches up, so the gap's growth is slowed (by roughly the averaging window), not removed;
in the depth network that is enough for the photometric term to hold the branches together (measured:
reports/bench_selfsup.md). Still no second model to pre-train and no gradient through the easy branch;
it costs one depth-net copy in memory and an update per step.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn


def make_teacher(depth_net: nn.Module) -> nn.Module:
    """A frozen copy of ``depth_net`` (same weights and buffers, no gradients), in train mode like the student."""
    teacher = copy.deepcopy(depth_net)
    for p in teacher.parameters():
        p.requires_grad_(False)
    return teacher.train()


@torch.no_grad()
def update_teacher(teacher: nn.Module, student: nn.Module, decay: float) -> None:
    """``teacher <- decay * teacher + (1 - decay) * student`` for every parameter and floating buffer
    (integer buffers such as BatchNorm's step counter are copied)."""
    for t, s in zip(teacher.parameters(), student.parameters()):
        t.lerp_(s.detach(), 1.0 - decay)
    for t, s in zip(teacher.buffers(), student.buffers()):
        if t.is_floating_point():
            t.lerp_(s, 1.0 - decay)
        else:
            t.copy_(s)


@contextmanager
def batch_statistics_only(net: nn.Module) -> Iterator[nn.Module]:
    """Inside, every BatchNorm of ``net`` in train mode normalises with the batch's own statistics and updates
    neither its running mean/variance nor its batch counter (``track_running_stats`` off for the pass): a
    forward pass with no side effect on the module's state. Modules in eval mode keep using their running
    statistics, as they would anyway."""
    norms = [m for m in net.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm) and m.track_running_stats]
    for m in norms:
        m.track_running_stats = False
    try:
        yield net
    finally:
        for m in norms:
            m.track_running_stats = True
