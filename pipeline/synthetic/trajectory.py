"""Ego trajectories: smooth speed profiles along the road, as functions of scene time ``tau``.

A :class:`Drive` maps ``tau`` (seconds) to the ego pose ``T_world_ego`` (ego frame: x forward,
y left, z up, origin on the road surface below the camera).  The abscissa along the road is the
integral of the speed profile; two drives built from the same :class:`DriveSpec` are identical,
which is how paired test sequences re-drive the same poses under other conditions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.geometry.transforms import euler_to_matrix
from pipeline.synthetic.world import Road

_DT = 1e-3  # integration step of the speed profile (s)
_ARC_STEP = 0.05  # resolution of the arc-length table (m)


@dataclass(frozen=True)
class DriveSpec:
    """``x_at_tau0``: centre-line abscissa at ``tau = 0``; the drive is defined on [tau_start, tau_end]."""

    x_at_tau0: float
    tau_start: float
    tau_end: float
    lane_offset: float
    speed_range: tuple[float, float]
    speed_period: float
    speed_phase: float
    yaw_wobble: float
    pitch_wobble: float
    wobble_phase: float
    history_amplitude: float = 0.0  # extra speed (m/s) applied only before tau = 0 (other poses there)
    history_phase: float = 0.0
    stop_at: float | None = None  # tau of the middle of a stop
    stop_duration: float = 0.0


def speed_profile(spec: DriveSpec, tau: np.ndarray) -> np.ndarray:
    """Speed (m/s) at ``tau``: a smooth oscillation within ``speed_range``, with an optional stop."""
    lo, hi = spec.speed_range
    v = lo + (hi - lo) * (0.5 + 0.5 * np.sin(2 * np.pi * tau / spec.speed_period + spec.speed_phase))
    if spec.history_amplitude:
        # Fades out over the 2 s before tau = 0, so drives that differ here share everything after.
        before = 1.0 - np.clip((tau + 2.0) / 2.0, 0.0, 1.0)
        before = before * before * (3 - 2 * before)
        v = v + spec.history_amplitude * np.sin(2 * np.pi * tau / (0.63 * spec.speed_period)
                                                + spec.history_phase) * before
        v = np.clip(v, lo, hi)
    if spec.stop_at is not None and spec.stop_duration > 0:
        ramp = 1.5  # seconds to brake / pull away (smooth)
        dist = np.abs(tau - spec.stop_at) - spec.stop_duration / 2
        x = np.clip(dist / ramp, 0.0, 1.0)
        v = v * x * x * (3 - 2 * x)
    return v


class Drive:
    def __init__(self, road: Road, spec: DriveSpec):
        self.road, self.spec = road, spec
        # Integrate the speed from tau = 0 in both directions so the pose at tau = 0 is exact.
        t_lo, t_hi = spec.tau_start - 1.0, spec.tau_end + 1.0
        n_neg = int(np.ceil(max(0.0, -t_lo) / _DT))
        n_pos = int(np.ceil(max(0.0, t_hi) / _DT))
        self._tau = np.arange(-n_neg, n_pos + 1) * _DT
        v = speed_profile(spec, self._tau)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * _DT)])
        self._s = s - s[n_neg]  # arc length relative to tau = 0
        # Arc-length table of the centre line around the drive, to convert arc length to abscissa.
        span = float(self._s[-1] - self._s[0]) + 40.0
        xs = spec.x_at_tau0 + np.arange(-span - 20.0, span + 20.0, _ARC_STEP)
        ds = np.sqrt(1.0 + road.slope(xs) ** 2) * _ARC_STEP
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]))])
        self._xs, self._arc = xs, arc - np.interp(spec.x_at_tau0, xs, arc)

    def abscissa(self, tau) -> np.ndarray:
        s = np.interp(tau, self._tau, self._s)
        return np.interp(s, self._arc, self._xs)

    def speed(self, tau) -> np.ndarray:
        return speed_profile(self.spec, np.asarray(tau, dtype=np.float64))

    def ego_pose(self, tau: float) -> np.ndarray:
        """``T_world_ego`` (4x4) at scene time ``tau``."""
        spec = self.spec
        x = float(self.abscissa(tau))
        px, py = self.road.place(x, spec.lane_offset)
        w = spec.wobble_phase
        yaw = float(self.road.heading(x)) + spec.yaw_wobble * np.sin(0.7 * tau + w)
        pitch = spec.pitch_wobble * np.sin(2.3 * tau + 1.7 * w)
        roll = 0.5 * spec.pitch_wobble * np.sin(1.9 * tau + 0.3 * w)
        t = np.eye(4)
        t[:3, :3] = euler_to_matrix(roll, pitch, yaw)
        t[:3, 3] = (px, py, 0.0)
        return t

    def ego_poses(self, taus) -> np.ndarray:
        return np.stack([self.ego_pose(float(t)) for t in np.atleast_1d(taus)])
