"""The CycleGAN ``linear`` LR policy (``models/networks.py get_scheduler``, docs/reference/model.md §4).

``factor(k) = 1 - max(0, k + epoch_count - n_epochs) / (n_epochs_decay + 1)`` for scheduler step ``k``
(``epoch_count`` = 1). We step it once per finished epoch, as train.py did until 2023, so 1-based
epoch ``e`` trains at ``factor(e - 1)``: ``n_epochs`` epochs at the initial LR, then ``n_epochs_decay``
epochs decaying linearly to ``1 / (n_epochs_decay + 1)`` of it. (Current master steps at the *start* of
each epoch, which shifts this by one and trains its last epoch at LR 0.)
"""

from __future__ import annotations

EPOCH_COUNT = 1  # the original's --epoch_count default


def lr_factor(epoch: int, n_epochs: int, n_epochs_decay: int) -> float:
    """Multiplier of the initial LR during 1-based ``epoch``."""
    step = epoch - 1
    return 1.0 - max(0, step + EPOCH_COUNT - n_epochs) / float(n_epochs_decay + 1)
