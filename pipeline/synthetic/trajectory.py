"""Ego trajectories: smooth speed profiles along the road, as functions of scene time ``tau``.

A :class:`Drive` maps ``tau`` (seconds) to the ego pose ``T_world_ego`` (ego frame: x forward,
y left, z up, origin on the road surface below the camera).  The abscissa along the road is the
integral of the speed profile; two drives built from the same :class:`DriveSpec` are identical,
which is how paired test sequences re-drive the same poses under other conditions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import DriveConfig
from pipeline.geometry.transforms import euler_to_matrix
from pipeline.synthetic.world import Road

_DT = 1e-3  # integration step of the speed profile (s)
_ARC_STEP = 0.05  # resolution of the arc-length table (m)
HISTORY_FADE_S = 0.6  # a run-specific speed history ends this long before tau = 0 (~5 m/s^2 at most)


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
    history_offset: float = 0.0  # extra speed (m/s) applied only before tau = 0 (other poses there)
    history_amplitude: float = 0.0  # ... plus an oscillation of this amplitude
    history_phase: float = 0.0
    stop_at: float | None = None  # tau of the middle of a stop
    stop_duration: float = 0.0


def drive_spec(
    cfg: DriveConfig, rng: np.random.Generator, x_at_tau0: float, tau_start: float, tau_end: float, **extra
) -> DriveSpec:
    """A :class:`DriveSpec` from the ``synth.drive`` params, with random phases drawn from ``rng``."""
    return DriveSpec(
        x_at_tau0=x_at_tau0,
        tau_start=tau_start,
        tau_end=tau_end,
        lane_offset=cfg.lane_offset_m,
        speed_range=cfg.speed_mps,
        speed_period=cfg.speed_period_s,
        speed_phase=float(rng.uniform(0, 2 * np.pi)),
        yaw_wobble=cfg.yaw_wobble_rad,
        pitch_wobble=cfg.pitch_wobble_rad,
        wobble_phase=float(rng.uniform(0, 2 * np.pi)),
        **extra,
    )


def speed_profile(spec: DriveSpec, tau: np.ndarray) -> np.ndarray:
    """Speed (m/s) at ``tau``: a smooth oscillation within ``speed_range``, with an optional stop."""
    lo, hi = spec.speed_range
    v = lo + (hi - lo) * (0.5 + 0.5 * np.sin(2 * np.pi * tau / spec.speed_period + spec.speed_phase))
    if spec.history_amplitude or spec.history_offset:
        # Fades out over the last HISTORY_FADE_S before tau = 0: drives that differ here share the rest.
        before = 1.0 - np.clip((tau + HISTORY_FADE_S) / HISTORY_FADE_S, 0.0, 1.0)
        before = before * before * (3 - 2 * before)
        v = (
            v
            + spec.history_offset * before
            + spec.history_amplitude
            * np.sin(2 * np.pi * tau / (0.63 * spec.speed_period) + spec.history_phase)
            * before
        )
        v = np.clip(v, lo, hi)
    if spec.stop_at is not None and spec.stop_duration > 0:
        ramp = 1.5  # seconds to brake / pull away (smooth)
        dist = np.abs(tau - spec.stop_at) - spec.stop_duration / 2
        x = np.clip(dist / ramp, 0.0, 1.0)
        v = v * x * x * (3 - 2 * x)
    return v


def _cumulative(values: np.ndarray, step: float) -> np.ndarray:
    """Trapezoidal running integral starting at 0 (``step`` may be negative)."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * step)])


class Drive:
    def __init__(self, road: Road, spec: DriveSpec):
        self.road, self.spec = road, spec
        # Integrate the speed outwards from tau = 0 in each direction separately, so everything at
        # tau >= 0 depends only on the speed at tau >= 0 (drives sharing it are bit-identical there).
        n_neg = int(np.ceil(max(0.0, -(spec.tau_start - 1.0)) / _DT))
        n_pos = int(np.ceil(max(0.0, spec.tau_end + 1.0) / _DT))
        tau_pos = np.arange(n_pos + 1) * _DT
        tau_neg = -np.arange(n_neg + 1) * _DT
        self._tau = np.concatenate([tau_neg[:0:-1], tau_pos])
        self._s = np.concatenate(
            [_cumulative(speed_profile(spec, tau_neg), -_DT)[:0:-1], _cumulative(speed_profile(spec, tau_pos), _DT)]
        )
        # Arc-length table of the centre line, on a grid fixed by the spec (not by the speeds).
        lo, hi = spec.speed_range
        n_x = int(np.ceil(((spec.tau_end - spec.tau_start + 4.0) * hi + 40.0) / _ARC_STEP))
        offsets = np.arange(-n_x, n_x + 1) * _ARC_STEP
        xs = spec.x_at_tau0 + offsets
        ds = np.sqrt(1.0 + road.slope(xs) ** 2)
        fwd = _cumulative(ds[n_x:], _ARC_STEP)
        back = _cumulative(ds[: n_x + 1][::-1], -_ARC_STEP)[::-1]
        self._xs, self._arc = xs, np.concatenate([back[:-1], fwd])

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
