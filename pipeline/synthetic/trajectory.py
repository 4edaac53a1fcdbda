"""Ego trajectories: smooth speed profiles along the road, as functions of scene time ``tau``.

A :class:`Drive` maps ``tau`` (seconds) to the ego pose ``T_world_ego`` (ego frame: x forward, y left,
z up, origin on the ground below the camera).  The distance driven is the integral of the speed
profile along the centre line (:meth:`pipeline.synthetic.road.Road.arc`); the ego keeps to its lane
centre ``lane_offset`` (signed: positive = left of the centre line, i.e. left-hand traffic) with a slow
lateral wander of ``lane_wobble`` metres over ``LANE_WOBBLE_LENGTH_M`` of road.  The pose follows the
ground: height ``h`` under the ego, pitch from the grade along the heading and roll from the grade across
it (``h`` depends on the world x only), plus small yaw / pitch / roll wobbles (lane keeping, suspension).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import DriveConfig
from pipeline.synthetic.road import Road

_DT = 5e-3  # integration step of the speed profile (s); trapezoidal, error << 1 mm over minutes
LANE_WOBBLE_LENGTH_M = 180.0  # wavelength of the lateral wander (m of road)
STOP_RAMP_S = 1.5  # seconds to brake / pull away around a stop (smooth)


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
    lane_wobble: float = 0.0
    lane_wobble_phase: float = 0.0
    stop_at: float | None = None  # tau of the middle of a stop
    stop_duration: float = 0.0


def drive_spec(
    cfg: DriveConfig,
    rng: np.random.Generator,
    x_at_tau0: float,
    tau_start: float,
    tau_end: float,
    traffic_side: int,
    **extra,
) -> DriveSpec:
    """A :class:`DriveSpec` from the ``synth.drive`` params, with random phases drawn from ``rng``;
    ``traffic_side`` +1 drives on the left (left-hand traffic), -1 on the right."""
    return DriveSpec(
        x_at_tau0=x_at_tau0,
        tau_start=tau_start,
        tau_end=tau_end,
        lane_offset=traffic_side * cfg.lane_centre_m,
        speed_range=cfg.speed_mps,
        speed_period=cfg.speed_period_s,
        speed_phase=float(rng.uniform(0, 2 * np.pi)),
        yaw_wobble=cfg.yaw_wobble_rad,
        pitch_wobble=cfg.pitch_wobble_rad,
        wobble_phase=float(rng.uniform(0, 2 * np.pi)),
        lane_wobble=cfg.lane_wobble_m,
        lane_wobble_phase=float(rng.uniform(0, 2 * np.pi)),
        **extra,
    )


def speed_profile(spec: DriveSpec, tau: np.ndarray) -> np.ndarray:
    """Speed (m/s) at ``tau``: a smooth oscillation within ``speed_range``, with an optional stop."""
    lo, hi = spec.speed_range
    v = lo + (hi - lo) * (0.5 + 0.5 * np.sin(2 * np.pi * tau / spec.speed_period + spec.speed_phase))
    if spec.stop_at is not None and spec.stop_duration > 0:
        dist = np.abs(tau - spec.stop_at) - spec.stop_duration / 2
        x = np.clip(dist / STOP_RAMP_S, 0.0, 1.0)
        v = v * x * x * (3 - 2 * x)
    return v


def rotation_zyx(roll, pitch, yaw) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` for arrays of angles: (N,3,3)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        -2,
    )


class Drive:
    def __init__(self, road: Road, spec: DriveSpec):
        self.road, self.spec = road, spec
        n = int(np.ceil((spec.tau_end - spec.tau_start + 2.0) / _DT))
        self._tau = spec.tau_start - 1.0 + np.arange(n + 1) * _DT
        v = speed_profile(spec, self._tau)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * _DT)])
        self._s = s - np.interp(0.0, self._tau, s)  # distance driven since tau = 0
        self._arc0 = float(road.arc(spec.x_at_tau0))

    def distance(self, tau) -> np.ndarray:
        """Distance driven along the road since ``tau = 0`` (negative before)."""
        return np.interp(tau, self._tau, self._s)

    def arc_at(self, tau) -> np.ndarray:
        """Centre-line arc position (:meth:`Road.arc`) of the ego at ``tau``."""
        return self._arc0 + self.distance(tau)

    def abscissa(self, tau) -> np.ndarray:
        return self.road.x_at_arc(self.arc_at(tau))

    def tau_at_abscissa(self, x: float) -> float:
        """First ``tau`` at which the ego reaches centre-line abscissa ``x``."""
        target = float(self.road.arc(x)) - self._arc0
        i = int(np.searchsorted(self._s, target))
        if i <= 0 or i >= len(self._s):
            raise ValueError(f"abscissa {x:.1f} m is outside the drive (tau {self.spec.tau_start}.."
                             f"{self.spec.tau_end})")
        s0, s1 = self._s[i - 1], self._s[i]
        return float(self._tau[i - 1] + (target - s0) / max(s1 - s0, 1e-12) * _DT)

    def speed(self, tau) -> np.ndarray:
        return speed_profile(self.spec, np.asarray(tau, dtype=np.float64))

    def lane(self, tau) -> tuple[np.ndarray, np.ndarray]:
        """Lateral offset of the ego and its derivative along the road (``dd/ds``) at ``tau``."""
        spec = self.spec
        k = 2 * np.pi / LANE_WOBBLE_LENGTH_M
        phase = k * self.distance(tau) + spec.lane_wobble_phase
        return spec.lane_offset + spec.lane_wobble * np.sin(phase), spec.lane_wobble * k * np.cos(phase)

    def ego_poses(self, taus) -> np.ndarray:
        """``T_world_ego`` (N,4,4) at scene times ``taus``."""
        spec, road = self.spec, self.road
        tau = np.atleast_1d(np.asarray(taus, dtype=np.float64))
        x = self.abscissa(tau)
        d, dd = self.lane(tau)
        px, py = road.place(x, d)
        w = spec.wobble_phase
        yaw = road.heading(x) + np.arctan(dd) + spec.yaw_wobble * np.sin(0.7 * tau + w)
        grade = road.grade(px)
        pitch = -np.arctan(grade * np.cos(yaw)) + spec.pitch_wobble * np.sin(2.3 * tau + 1.7 * w)
        roll = np.arctan(-grade * np.sin(yaw)) + 0.5 * spec.pitch_wobble * np.sin(1.9 * tau + 0.3 * w)
        t = np.tile(np.eye(4), (len(tau), 1, 1))
        t[:, :3, :3] = rotation_zyx(roll, pitch, yaw)
        t[:, :3, 3] = np.stack([px, py, road.height(px)], -1)
        return t

    def ego_pose(self, tau: float) -> np.ndarray:
        """``T_world_ego`` (4x4) at scene time ``tau``."""
        return self.ego_poses([tau])[0]
