"""Stretches of one drive: the cut of a run's frames into pieces of travelled distance.

One definition, used wherever frames of a drive are grouped because neighbours are near-copies: the
clusters of the RobotCar test set (``pipeline/evaluation/clusters.py``) and the leave-one-stretch-out
mean-depth prior of the synthetic world's realism figures (``pipeline/synthetic/realism.py``).

Frames are taken in timestamp order. A stretch starts at a frame and takes the following frames while
the distance travelled from its first frame (the sum of the steps between consecutive camera centres)
stays below ``stretch_m``. A new stretch also starts after a time step longer than
:data:`STRETCH_GAP_S` (frames missing between them, so their step no longer measures the route
driven), and where the frames switch between having a pose and not having one. Frames without a pose
form stretches of ``fallback_frames`` consecutive frames instead. A stop keeps its frames in one
stretch, however long it lasts.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

#: a time step between consecutive frames of a run longer than this starts a new stretch (seconds)
STRETCH_GAP_S = 60.0
US_PER_S = 1e6


def stretch_indices(timestamps_us: Sequence[int], positions: Sequence[Optional[np.ndarray]], stretch_m: float,
                    fallback_frames: int) -> list[int]:
    """Stretch index (0, 1, ...) of each frame of one run, given in timestamp order (module docstring).

    ``positions[i]`` is the camera centre of frame ``i`` in metres, or None where it has no pose."""
    if stretch_m <= 0 or fallback_frames < 1:
        raise ValueError(f"need stretch_m > 0 and fallback_frames >= 1, got {stretch_m}, {fallback_frames}")
    if len(timestamps_us) != len(positions):
        raise ValueError(f"need one position per timestamp, got {len(positions)} for {len(timestamps_us)}")
    out: list[int] = []
    index, travelled, members = -1, 0.0, 0
    for i, (t, pos) in enumerate(zip(timestamps_us, positions)):
        new = i == 0 or (pos is None) != (positions[i - 1] is None) or \
            (t - timestamps_us[i - 1]) / US_PER_S > STRETCH_GAP_S
        if not new and pos is not None:
            travelled += float(np.linalg.norm(pos - positions[i - 1]))
            new = travelled >= stretch_m
        elif not new:
            new = members >= fallback_frames
        if new:
            index, travelled, members = index + 1, 0.0, 0
        members += 1
        out.append(index)
    return out
