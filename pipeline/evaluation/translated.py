"""The day test frames translated to each challenging condition by the dataset's CycleGAN (the transfer gap).

A model trained on day images and their GAN translations (paper Eq. 4) is scored on night / rain test frames
that were rendered (synthetic world) or recorded (real data). When a module helps there, two things differ
from training at once: the condition, and the gap between what the GAN makes of a day image and a real night
image. With ``eval.translated_day_test: true``, ``evaluate`` also scores, beside every challenging condition
``c`` of the test set, the condition ``translated_key(c)`` (``night_translated``, ``day-rain_translated``):
the **day** test frames translated to ``c`` by the GAN's day -> target generator ``G_A`` (the generator of the
training translations; stage ``gan_translate_day_test``,
:func:`pipeline.translation.translate.translate_day_test_frames`), each scored against its **day** frame's own
GT, with the day frames' frame ids and hence clusters. Only the GAN and the day test frames are needed (no
paired renders), so it runs on the real datasets too. A module that helps on ``night_translated`` but not on
``night`` points at the translation's gap to the test set's night, not at the module
(:mod:`pipeline.evaluation.claims`: the translated claims, paired between rows on the same images, and each
row's transfer gap). The translated frames are the day frames, not the night ones: a row's night minus
``night_translated`` holds the GAN's gap to night *and* whatever else differs between the two frame sets
(places, traffic, GT coverage).

The translations live under ``<root>/<target>/<image path of the day frame>`` with a ``translated.json`` per
target. With ``eval.test_time_translation`` too, the rendered conditions are translated to day first
(:mod:`pipeline.evaluation.test_time`) and the translated conditions are scored as ``G_A`` made them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from pipeline.config import SOURCE_CONDITION
from pipeline.data.errors import DataError
from pipeline.evaluation.test_time import records_by_condition
from pipeline.evaluation.testset import CONDITION_KEYS, EvalFrame, TestSet, is_translated, translated_key

STAGE = "gan_translate_day_test"
SWITCH = "eval.translated_day_test"
WHAT = "translated day test frames"
#: the ``source`` the stage writes in its record (pipeline.translation.translate.translate_day_test_frames)
SOURCE = "day-test"


def _translated_frames(day_frames: list[EvalFrame], frames_dir: Path, folder: Path, key: str) -> list[EvalFrame]:
    """The day frames with their translation under ``folder`` as image and ``key`` as condition (id and GT kept);
    DataError naming the first translation that is missing."""
    out = []
    for frame in day_frames:
        image = folder / frame.image.relative_to(frames_dir)
        if not image.is_file():
            raise DataError(f"{image}: no translation of day test frame {frame.frame_id} ({frame.image}); the "
                            f"translations are older than the frames, re-run {STAGE}")
        out.append(dataclasses.replace(frame, condition=key, image=image))
    return out


def add_translated_conditions(test_set: TestSet, frames_dir: str | Path, root: str | Path) -> tuple[TestSet, dict]:
    """``test_set`` with, right after each challenging condition, its translated condition (module docstring).

    Returns the new test set and ``{translated key: {rendered, target, images, checkpoint_sha256}}``. DataError
    (naming the file and the fix) when the test set has no day frames, a challenging condition has no
    translation, the translation is unavailable (``translation.source: precomputed``; the stage run with the
    switch off) or stale (a day frame's translation missing)."""
    frames_dir, root = Path(frames_dir), Path(root)
    day = CONDITION_KEYS[test_set.dataset][SOURCE_CONDITION]
    challenging = [c for c in test_set.conditions if c != day and not is_translated(c)]
    day_frames = test_set.of(day)
    if not day_frames:
        raise DataError(f"{frames_dir}: no {day} test frames with GT to score translated; set {SWITCH}=false")
    by_condition = records_by_condition(root, test_set.dataset, WHAT, SOURCE, STAGE, SWITCH)
    missing = [c for c in challenging if c not in by_condition]
    if missing:
        raise DataError(f"{root}: no {WHAT} for the test condition(s) {missing} (have {sorted(by_condition) or 'none'}"
                        f"); add their GAN to translation.targets or set {SWITCH}=false")
    frames, conditions, used = list(test_set.frames), [], {}
    no_gt = dict(test_set.no_gt)
    for condition in test_set.conditions:
        conditions.append(condition)
        if condition not in challenging:
            continue
        target, folder, record = by_condition[condition]
        key = translated_key(condition)
        frames += _translated_frames(day_frames, frames_dir, folder, key)
        conditions.append(key)
        no_gt[key] = test_set.no_gt.get(day, 0)  # the day targets without GT are not scored translated either
        used[key] = {"rendered": condition, "target": target, "images": len(day_frames),
                     "checkpoint_sha256": record.get("checkpoint_sha256")}
    return dataclasses.replace(test_set, frames=tuple(frames), conditions=tuple(conditions), no_gt=no_gt), used


def translated_note(used: dict, dataset: str) -> str:
    """The report's note on the translated conditions (``used`` as :func:`add_translated_conditions` returns)."""
    day = CONDITION_KEYS[dataset][SOURCE_CONDITION]
    parts = [f"{key} = the {v['images']} {day} test frames translated to {v['rendered']} by the {v['target']} GAN's "
             f"G_A, scored against their own {day} GT" for key, v in used.items()]
    return (f"translated conditions: {'; '.join(parts)} (the {day} frames and clusters: a gap to the condition's own "
            "test frames holds the GAN's gap to that condition and whatever else differs between the two frame sets)")
