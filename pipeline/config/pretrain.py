"""Schema of the ``pretrain`` section: the in-domain encoder a training row can start from instead of ImageNet.

With ``model.init: pretrained`` every row of a dataset starts its depth encoder from one shared encoder: a
Monodepth2 run (baseline decoder, no L_sd) on that dataset's day-clear samples with the rows' pose source,
``steps_factor`` times as long as a row (``pipeline/train/pretrain.py``, ``docs/pretraining.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from pipeline.config.schema import Range, Seed


@dataclass(frozen=True)
class PretrainConfig:
    # the pretraining run lasts this many times a row's budget (train.profiles.<profile>: epochs and the
    # last-LR epochs both multiplied), so the shared encoder has seen more than any row trains on it
    steps_factor: Annotated[int, Range(1, 1000)] = 4
    # torch init and data order of the pretraining run; not train.seed, so the seeds of a row share one encoder
    seed: Seed = 0
