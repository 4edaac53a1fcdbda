"""Test-time translation: scoring a model on challenging test images translated back to day (Table 1).

Paper §4.3: "Monodepth2 + cycleGAN indicates that the Monodepth2 model is trained on daytime images and
translates nighttime images into daytime for testing". The translations are made by the
``gan_translate_test`` stage (``pipeline.translation.translate.translate_test_frames``, the GAN's target ->
day generator ``G_B``) into ``<root>/<target>/<image path>`` with a ``translated.json`` per target; with
``eval.test_time_translation: true`` :func:`apply_test_time_translation` points every test frame of a
translated condition at its translation. Day frames, the GT and the pose evaluation (which reads the
sequences' own frames) are unchanged. :func:`records_by_condition` reads a folder of per-target translations
(also those of the day test frames, :mod:`pipeline.evaluation.translated`).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from pipeline.config import TARGET_CONDITIONS
from pipeline.data.errors import DataError
from pipeline.evaluation.testset import CONDITION_KEYS, TestSet, is_translated

RECORD_FILE = "translated.json"  # the translation stage's record (pipeline.translation.translate.RECORD_FILE)
STAGE = "gan_translate_test"
SWITCH = "eval.test_time_translation"


def _records(root: Path, what: str, stage: str, switch: str) -> dict[str, tuple[Path, dict]]:
    """target -> (folder, record) of every translated target under ``root``."""
    if not root.is_dir():
        raise DataError(f"{root}: expected the {what} (one folder per target with {RECORD_FILE}); run the {stage} "
                        f"stage (dvc repro {stage}) or set {switch}=false")
    out = {}
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        path = folder / RECORD_FILE
        try:
            record = json.loads(path.read_text())
        except FileNotFoundError:
            raise DataError(f"{path}: missing; the folder is not a finished translation, re-run {stage}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise DataError(f"{path}: expected the translation record as JSON ({e})") from None
        if not isinstance(record, dict):
            raise DataError(f"{path}: expected a JSON object, got {type(record).__name__}")
        out[folder.name] = (folder, record)
    return out


def records_by_condition(root: str | Path, dataset: str, what: str, source: str, stage: str, switch: str
                         ) -> dict[str, tuple[str, Path, dict]]:
    """Metrics key of the condition -> (target, folder, record) of every translation under ``root`` (one folder
    per GAN target, as ``stage`` writes them with ``source`` in their record). DataError (naming the file and
    the fix: run ``stage`` or set ``switch`` false) for a missing or unfinished folder, an unknown target, a
    translation that is unavailable, of another dataset or of other frames."""
    keys = CONDITION_KEYS[dataset]
    out: dict[str, tuple[str, Path, dict]] = {}
    for target, (folder, record) in _records(Path(root), what, stage, switch).items():
        condition = TARGET_CONDITIONS.get(target)
        if condition is None:
            raise DataError(f"{folder}: unknown target {target!r}; expected one of {sorted(TARGET_CONDITIONS)}")
        if record.get("source") == "unavailable":
            raise DataError(f"{folder / RECORD_FILE}: no {what} to {condition!r}: "
                            f"{record.get('reason', 'no reason recorded')}; or set {switch}=false")
        if record.get("dataset") not in (None, dataset):
            raise DataError(f"{folder / RECORD_FILE}: translations of {record.get('dataset')}, evaluating {dataset}")
        if record.get("source") not in (None, source):
            raise DataError(f"{folder / RECORD_FILE}: translations of the {record.get('source')!r} frames, expected "
                            f"the {what} of stage {stage} ({source!r})")
        out[keys.get(condition, condition)] = (target, folder, record)
    return out


def apply_test_time_translation(test_set: TestSet, frames_dir: str | Path, root: str | Path) -> tuple[TestSet, dict]:
    """``test_set`` with the images of every challenging condition replaced by their day translations.

    Returns the new test set and ``{condition key: {target, images, checkpoint_sha256}}``. DataError (naming
    the file and the fix) when a challenging condition of the test set has no translation, the
    translation is unavailable (``translation.source: precomputed``) or stale (a test frame missing)."""
    frames_dir, root = Path(frames_dir), Path(root)
    keys = CONDITION_KEYS[test_set.dataset]
    by_condition = records_by_condition(root, test_set.dataset, "test-time translations", "test", STAGE, SWITCH)
    challenging = [c for c in test_set.conditions if c != keys.get("day-clear") and not is_translated(c)]
    untranslated = [c for c in challenging if c not in by_condition]
    if untranslated:
        raise DataError(f"{root}: no test-time translation for the test condition(s) {untranslated} (have "
                        f"{sorted(by_condition) or 'none'}); add their GAN to translation.targets or set "
                        "eval.test_time_translation=false")
    frames, used = [], {}
    for frame in test_set.frames:
        if frame.condition not in challenging:
            frames.append(frame)
            continue
        target, folder, record = by_condition[frame.condition]
        translated = folder / frame.image.relative_to(frames_dir)
        if not translated.is_file():
            raise DataError(f"{translated}: no translation of test frame {frame.frame_id} ({frame.image}); the "
                            f"translations are older than the frames, re-run gan_translate_test")
        frames.append(dataclasses.replace(frame, image=translated))
        entry = used.setdefault(frame.condition, {"target": target, "images": 0,
                                                  "checkpoint_sha256": record.get("checkpoint_sha256")})
        entry["images"] += 1
    return dataclasses.replace(test_set, frames=tuple(frames)), used
