"""Use a CycleGAN trained earlier instead of training one (``translation.reuse``).

DVC cannot freeze one entry of a ``foreach`` stage (``dvc freeze gan_train@robotcar-night`` fails), and the
GAN stage depends on the extracted frames, so changing the RobotCar crop setting (``-S extract.robotcar.
setting=Mstar``) would retrain the GAN. With ``translation.reuse: {<key>: <folder>}`` the ``gan_train@<key>``
stage copies the generators of ``<folder>`` (a finished ``models/cyclegan/<key>`` copied out of DVC's way)
into its output in seconds, so a crop change re-translates and re-pairs with the same GAN. The generators are
fully convolutional: one trained on M crops translates M* crops.

DVC does not hash ``<folder>`` (it is a param value, not a dependency); ``train.json`` records the sha256 of
every copied file, so a changed folder shows in the output's hash the next time the stage runs: after
replacing the folder, run ``dvc repro --force gan_train@<key>``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from pipeline.models.checkpoint import load_checkpoint
from pipeline.translation.train import TRAIN_FILE
from pipeline.utils.atomic import atomic_directory
from pipeline.utils.hashing import sha256_file

#: the files a reused GAN must have (translation uses G_A; test-time translation G_B)
REQUIRED = ("latest_net_G_A.pth", "latest_net_G_B.pth")
#: files copied when present (the discriminators are not needed to translate)
OPTIONAL = ("latest_net_D_A.pth", "latest_net_D_B.pth")


class ReuseError(ValueError):
    """A reuse folder that does not hold a trained GAN."""


def reuse_trained(src: str | Path, out: str | Path, meta: dict) -> dict:
    """Copy the trained GAN of ``src`` into ``out`` (atomically) with a ``train.json`` that says so."""
    src, out = Path(src), Path(out)
    if not src.is_dir():
        raise ReuseError(f"{src}: expected a trained CycleGAN folder (translation.reuse of {meta.get('key')}: a "
                         "copy of models/cyclegan/<key>), got no such directory")
    for name in REQUIRED:
        if not (src / name).is_file():
            raise ReuseError(f"{src / name}: expected the generator of a trained CycleGAN (translation.reuse), got "
                             "no such file")
        load_checkpoint(src / name)  # a readable state dict, or a one-line CheckpointError
    original = {}
    if (src / TRAIN_FILE).is_file():
        try:
            original = json.loads((src / TRAIN_FILE).read_text())
        except json.JSONDecodeError as e:
            raise ReuseError(f"{src / TRAIN_FILE}: expected the GAN's training record (JSON), got {e}") from None
        trained_for = (original.get("dataset"), original.get("target"))
        if None not in trained_for and trained_for != (meta.get("dataset"), meta.get("target")):
            raise ReuseError(f"{src}: expected a {meta.get('dataset')} day -> {meta.get('target')} GAN for "
                             f"{meta.get('key')}, got one trained for {trained_for[0]} -> {trained_for[1]}")
    names = [n for n in REQUIRED + OPTIONAL if (src / n).is_file()]
    record = meta | {"source": "reuse", "reused_from": str(src), "sha256": {n: sha256_file(src / n) for n in names},
                     "reused_train_record": original}
    with atomic_directory(out) as tmp:
        for name in names:
            shutil.copyfile(src / name, tmp / name)
        (tmp / TRAIN_FILE).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    return record
