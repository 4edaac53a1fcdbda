"""The on-disk layout of paired renders: one frame rendered under several conditions (synthetic world only).

Written by ``promptmono synth-paired`` (:mod:`pipeline.synthetic.paired`), read by the translation score
(:mod:`pipeline.translation.score`)::

    <out>/<dataset>/paired.json                  the record (below)
    <out>/<dataset>/<condition>/<frame><ext>     the frame under that condition, processed as extracted

``paired.json``: ``dataset``, ``raw_root`` (the raw tree the frames belong to: the extraction must read the
same tree for the renders to be its frames), ``conditions``, ``frames`` (names), ``image_ext``,
``processing`` (what was applied, in words) and ``source`` (profile and seed of the world).
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.data.errors import DataError

RECORD_FILE = "paired.json"
RECORD_KEYS = ("dataset", "raw_root", "conditions", "frames", "image_ext")


def image_path(folder: Path, condition: str, frame: str, ext: str) -> Path:
    """Where frame ``frame`` under ``condition`` lives in a dataset's paired folder."""
    return Path(folder) / condition / f"{frame}{ext}"


def read_record(folder: Path) -> dict:
    """The ``paired.json`` of a dataset's paired folder; DataError if absent or incomplete."""
    path = Path(folder) / RECORD_FILE
    if not path.is_file():
        raise DataError(f"{path}: expected the record of paired renders (promptmono synth-paired), got none")
    record = json.loads(path.read_text())
    missing = [k for k in RECORD_KEYS if k not in record]
    if missing:
        raise DataError(f"{path}: expected keys {list(RECORD_KEYS)}, missing {missing}")
    return record
