"""The split sizes the protocols publish, and a comparison of an extraction's counts with them.

A trimmed test list, a partial download or a different static filter changes how many frames are scored; the
extraction records every split's count beside the published one (``summary.json``, the manifest metadata,
the evaluation report's header) and warns on a difference. Sources: ``docs/reference/datasets.md`` §1.3 (ADDS, RNW/STEPS
list files) and §2.1 (md4all nuScenes). On the synthetic world every count differs (it is small): the
warning says so, it is not an error.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Mapping, Optional

#: protocol -> {(split, condition | "md4all"): (published count, where it is published)}
PUBLISHED_COUNTS: dict[str, dict[tuple[str, str], tuple[int, str]]] = {
    # ADDS (Table 1 M rows): splits/oxford_day_451 and oxford_night_411 val_files.txt; train_files.txt lines
    "robotcar_adds": {
        ("test", "day-clear"): (451, "ADDS splits/oxford_day_451/val_files.txt"),
        ("test", "night"): (411, "ADDS splits/oxford_night_411/val_files.txt"),
        ("train", "day-clear"): (21932, "ADDS splits/oxford_day/train_files.txt"),
        ("train", "night"): (22811, "ADDS splits/oxford_night/train_files.txt"),
    },
    # RNW / STEPS (Table 1 M* rows): split_files/robotcar/<run>/{test,train}_split.txt (frames, not lines)
    "robotcar_rnw": {
        ("test", "night"): (411, "RNW split_files/robotcar/2014-12-16-18-44-24/test_split.txt"),
        ("test", "day-clear"): (159, "RNW split_files/robotcar/2014-12-09-13-21-02/test_split.txt"),
        ("train", "day-clear"): (21302, "RNW split_files/robotcar/2014-12-09-13-21-02/train_split.txt"),
        ("train", "night"): (19636, "RNW split_files/robotcar/2014-12-16-18-44-24/train_split.txt"),
    },
    # md4all (Tables 2-4): 15 129 dynamic day-clear training keyframes; "test" = the official val split
    "nuscenes_md4all": {
        ("train", "md4all"): (15129, "md4all train_samples_dynamic.json (day-clear, >= 0.5 m/s)"),
        ("test", "day-clear"): (4449, "md4all evaluator: official val, day-clear"),
        ("test", "night"): (602, "md4all evaluator: official val, night-clear + night-rain"),
        ("test", "day-rain"): (968, "md4all evaluator: official val, day-rain"),
    },
}


@dataclass(frozen=True)
class CountCheck:
    split: str
    condition: str  # a condition, or "md4all" (nuScenes' depth-training subset)
    extracted: int
    published: int
    source: str

    @property
    def matches(self) -> bool:
        return self.extracted == self.published

    def warning(self, protocol: str) -> str:
        return (f"{self.split} {self.condition}: {self.extracted} frames extracted, {self.published} published "
                f"({protocol}: {self.source}); a trimmed list, a partial download or the synthetic world")


def compare_counts(protocol: Optional[str], extracted: Mapping[tuple[str, str], int]) -> list[CountCheck]:
    """One check per published count of ``protocol`` (None or unknown: no published counts, an empty list)."""
    published = PUBLISHED_COUNTS.get(protocol or "", {})
    return [CountCheck(split, condition, int(extracted.get((split, condition), 0)), count, source)
            for (split, condition), (count, source) in published.items()]


def count_report(protocol: Optional[str], checks: list[CountCheck], why_none: str = "") -> dict:
    """The ``published_counts`` block of a summary / manifest metadata: every check and the warnings."""
    return {
        "protocol": protocol,
        "checks": [asdict(c) | {"matches": c.matches} for c in checks],
        "warnings": [c.warning(protocol or "") for c in checks if not c.matches],
        **({"none": why_none} if not checks and why_none else {}),
    }
