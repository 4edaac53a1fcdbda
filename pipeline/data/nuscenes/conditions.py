"""The condition of a nuScenes scene, from its free-text description (weather and light are not schematized)."""

from __future__ import annotations

CONDITIONS = ("day-clear", "night", "day-rain")


def condition_from_description(description: str) -> str:
    """Case-insensitive substring tests: 'night' -> ``night``, else 'rain' -> ``day-rain``, else ``day-clear``.

    This is md4all's weather rule (docs/reference/datasets.md §2.1: night-clear and night-rain both count as ``night``)
    and the devkit maintainers' advice (docs/reference/raw_formats.md §B6). 'after rain' counts as rain, as in md4all.
    The extractor reads conditions with it, and the synthetic writer checks its descriptions against it.
    """
    text = description.lower()
    if "night" in text:
        return "night"
    if "rain" in text:
        return "day-rain"
    return "day-clear"
