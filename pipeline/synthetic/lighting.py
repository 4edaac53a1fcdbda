"""Light in the synthetic world, in physical units: illuminance (lux) on surfaces, radiance (cd/m^2) of
emitters and of the sky.  A Lambertian surface of albedo ``rho`` under illuminance ``E`` has radiance
``rho E / pi``.

Sources and their constants (typical published values for each kind of source):

* **Sun** (clear day): 90 klx at normal incidence from :data:`SUN_DIRECTION` (38 deg elevation), with shadow
  rays (:mod:`shadows`).  **Sky**: a dome giving 18 klx on a horizontal surface on a clear day, 6 klx under
  rain clouds; surfaces see ``(1 + n_z) / 2`` of it, and ``(1 - n_z) / 2`` of the light bounced off the ground.
* **Street lamps** (night): high-pressure sodium (orange), peak intensity 1400 cd, a downward distribution
  ``I(psi) = I0 (0.45 + 0.55 cos psi)`` (psi from the nadir) that fades out towards the horizontal and keeps
  3 % of the peak above it (light from the refractor): ~40 lux under a lamp 5.7 m up, a few lux between
  lamps.  The K nearest lamps of each point cast shadow rays; farther ones add their (weak) light unshadowed.
* **Headlights** (night and rain): a low-beam pattern, 15 kcd per lamp at 2 deg below the horizontal with a
  Gaussian horizontal spread (~20 deg) and a sharp cut-off above the horizontal, above which only 3 % of the
  peak remains (what the driver of an oncoming car, or a camera, looks into).  Every lit vehicle
  (``scene.headlights``) and the ego car carry a pair; they light the scene as spot lights (no shadow rays).
* **Emitters** seen directly: lamp bulbs, headlights and tail lights as small discs of their luminous
  intensity towards the camera (:func:`point_emitters`); lamp-head housings, lit windows (60 cd/m^2) and car
  lamp lenses as emitting surfaces.  At night exposures these are thousands of times brighter than the road
  and saturate the sensor.
* **Lamp light bounced by the ground** (night): the ground under each lamp reflects ``rho_g = 0.2`` of the
  lamp's downward flux ``Phi`` back up as a Lambertian disc about the lamp's mounting height across, modelled
  as an upward source at the lamp's foot of intensity ``rho_g Phi / pi * cos(theta)`` whose ``1/d^2`` is
  softened by that height: it lights facades and the undersides of things near lamps.  Where the lamp faces a
  surface, the bounce shares the lamp's shadow rays (what hides a lamp from a point hides the ground under it).
* **Night ambient**: urban sky glow (0.03 lux clear, 0.1 lux overcast) plus 0.05 lux of light scattered
  from farther away, reaching downward-facing surfaces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.synthetic import world as W
from pipeline.synthetic.noise import fbm
from pipeline.synthetic.shadows import point_light_visibility, sun_visibility

_REC709 = np.array([0.2126, 0.7152, 0.0722])


def _colour(rgb) -> np.ndarray:
    """An RGB colour scaled to unit luminance (so intensities are in photometric units)."""
    rgb = np.asarray(rgb, np.float64)
    return (rgb / (rgb @ _REC709)).astype(np.float32)


@dataclass(frozen=True)
class Lighting:
    """What lights the scene under one render condition."""

    sun: bool
    sky: str  # clear | overcast | night | night-overcast
    sky_lx: float  # sky-dome illuminance on a horizontal surface (lux)
    bounce_lx: float  # light scattered back up by the ground (lux, reaching downward-facing surfaces)
    street_lamps: bool
    vehicle_lights: bool  # lit vehicles and the ego car have their lamps on
    wet: bool
    rain: bool
    haze_distance_m: float  # extinction length of the air (rain and mist shorten it)
    incident_lx: float  # typical illuminance on the street (lux), for a fixed, incident-metered exposure


SUN_ELEVATION_RAD, SUN_AZIMUTH_RAD = 0.66, 0.35
SUN_DIRECTION = np.array(
    [
        np.cos(SUN_ELEVATION_RAD) * np.cos(SUN_AZIMUTH_RAD),
        np.cos(SUN_ELEVATION_RAD) * np.sin(SUN_AZIMUTH_RAD),
        np.sin(SUN_ELEVATION_RAD),
    ]
)
SUN_LX = 90_000.0
SUN_COLOUR = _colour((1.0, 0.95, 0.86))
SKY_TINT = _colour((0.85, 0.93, 1.08))
_DAY_SKY_LX = 18_000.0
_DAY_GROUND_LX = _DAY_SKY_LX + SUN_LX * np.sin(SUN_ELEVATION_RAD)  # sunlit horizontal ground
_NIGHT_STREET_LX = 10.0  # average road illuminance of a lit urban street
LIGHTING = {
    "day-clear": Lighting(True, "clear", _DAY_SKY_LX, 0.2 * _DAY_GROUND_LX, False, False, False, False, 900.0,
                          _DAY_GROUND_LX),
    "night": Lighting(False, "night", 0.03, 0.05, True, True, False, False, 400.0, _NIGHT_STREET_LX),
    "day-rain": Lighting(False, "overcast", 6000.0, 900.0, False, True, True, True, 170.0, 6000.0),
    "night-rain": Lighting(False, "night-overcast", 0.1, 0.05, True, True, True, True, 150.0, _NIGHT_STREET_LX),
}

LAMP_PEAK_CD = 1000.0
LAMP_MOUNTING_HEIGHT_M = 5.7  # light centre above the ground it stands on
GROUND_BOUNCE_ALBEDO = 0.2  # asphalt and paving under the lamps
LAMP_COLOUR = _colour((1.0, 0.58, 0.20))  # high-pressure sodium
LAMP_BULB_RADIUS_M = 0.22  # the refractor seen from below
LAMP_HOUSING_CD_M2 = 300.0  # the lamp head's own glow (its sides and bottom, when the lamp works)
WINDOW_CD_M2 = 60.0
WINDOW_COLOUR = _colour((1.0, 0.75, 0.42))
HEADLAMP_LENS_CD_M2 = 2.0e4
TAIL_LAMP_CD_M2 = 150.0
HEADLIGHT_PEAK_CD = 15_000.0  # per lamp
HEADLIGHT_COLOUR = _colour((1.0, 0.93, 0.80))
HEADLIGHT_SPREAD_RAD = 0.35  # horizontal Gaussian width of the beam
HEADLIGHT_AIM_RAD = -0.035  # beam centre below the horizontal
HEADLIGHT_DROP_RAD = 0.09  # vertical Gaussian width below the aim
HEADLIGHT_CUTOFF_RAD, HEADLIGHT_GLARE_FRACTION = 0.0, 0.03
HEADLIGHT_LATERAL_M = 0.62  # lamp offset from the car's centre line
HEADLIGHT_RADIUS_M = 0.09
TAIL_LIGHT_CD, TAIL_LIGHT_RADIUS_M = 12.0, 0.07
TAIL_COLOUR = _colour((1.0, 0.04, 0.02))
# Ego headlights in the ego frame (x forward, y left, z up).
EGO_HEADLIGHTS = ((1.6, 0.72, 0.65), (1.6, -0.72, 0.65))
_NEAR_M2 = 0.05  # softening of 1/d^2 at the source (a lamp is not a point)


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


# --- sky -----------------------------------------------------------------------------------------------


def sky_radiance(sky: str, dirs: np.ndarray) -> np.ndarray:
    """Radiance (N,3) of the sky in directions ``dirs`` (N,3), a function of direction only."""
    up = np.clip(dirs[:, 2], -0.2, 1.0)
    dz = np.maximum(up, 0.03)
    cx, cy = dirs[:, 0] / dz, dirs[:, 1] / dz
    if sky == "clear":
        e = np.sqrt(np.clip(up, 0.0, 1.0))[:, None]
        base = (1 - e) * np.array([0.80, 0.85, 0.93]) + e * np.array([0.32, 0.52, 0.86])
        cloud = _smoothstep(0.5, 0.75, fbm(cx * 0.9, cy * 0.9, 41, 5))[:, None]
        return (12000.0 * (base * (1 - 0.8 * cloud) + 0.95 * 0.8 * cloud)).astype(np.float32)
    glow = np.exp(-np.clip(up, 0, 1) * 7.0)[:, None] * _colour((1.0, 0.62, 0.30))
    if sky == "night":
        return (0.008 * _colour((0.5, 0.6, 1.0)) + 0.06 * glow).astype(np.float32)
    texture = (1.0 + 0.2 * (fbm(cx * 0.5, cy * 0.5, 42, 4) - 0.5))[:, None]
    if sky == "night-overcast":  # clouds lit from below by the city
        return (texture * (0.05 * _colour((1.0, 0.7, 0.45)) + 0.10 * glow)).astype(np.float32)
    # CIE overcast sky: L(up) = Lz (1 + 2 up) / 3 with Lz = 9 E / (7 pi) for horizontal illuminance E.
    zenith = 9.0 * LIGHTING["day-rain"].sky_lx / (7.0 * np.pi)
    grey = zenith * (1 + 2 * np.clip(up, 0.0, 1.0)) / 3
    return (texture * grey[:, None] * _colour((1.0, 1.01, 1.04))).astype(np.float32)


# --- illuminance on surface points ------------------------------------------------------------------------


def ambient_lux(lighting: Lighting, normals: np.ndarray) -> np.ndarray:
    """(N,3) sky and ground-bounce illuminance on surfaces with unit ``normals``."""
    nz = normals[:, 2:3]
    return (lighting.sky_lx * (0.5 + 0.5 * nz) * SKY_TINT + lighting.bounce_lx * (0.5 - 0.5 * nz)).astype(np.float32)


def sun_lux(scene, points: np.ndarray, normals: np.ndarray, shadows: bool = True) -> np.ndarray:
    """(N,3) direct sun illuminance ``E_sun max(0, n . s)``, times the sun's visibility (shadow rays)."""
    sun = SUN_DIRECTION.astype(np.float32)
    cos = np.clip(normals @ sun, 0.0, None)
    if shadows:
        cos = cos * sun_visibility(scene, points, normals, SUN_DIRECTION)
    return (SUN_LX * cos)[:, None] * SUN_COLOUR


def lamp_intensity(cos_from_nadir: np.ndarray) -> np.ndarray:
    """Luminous intensity (cd) of a street lamp in a direction ``psi`` from straight down."""
    below = np.clip(cos_from_nadir * 4.0, 0.0, 1.0) * (0.45 + 0.55 * np.clip(cos_from_nadir, 0.0, 1.0))
    return LAMP_PEAK_CD * (0.03 + 0.97 * below)


def _downward_flux(peak_cd: float) -> float:
    """Luminous flux (lm) a lamp sends below the horizontal: the integral of I(psi) over the lower hemisphere."""
    c = np.linspace(0.0, 1.0, 2001)  # cos psi; d omega = 2 pi d(cos psi)
    return float(2 * np.pi * np.trapz(lamp_intensity(c), c) * peak_cd / LAMP_PEAK_CD)


def _lamps_in_reach(scene, centre: np.ndarray, reach_m: float) -> np.ndarray:
    lamps = np.asarray(scene.lamps, np.float64).reshape(-1, 3)
    return lamps[np.linalg.norm(lamps - centre, axis=1) < reach_m]


def lamp_lux(scene, points, normals, centre, reach_m: float, shadowed: int) -> np.ndarray:
    """(N,3) illuminance from the street lamps within ``reach_m`` of ``centre``; each point's ``shadowed``
    nearest lamps are tested with shadow rays (0: no shadows)."""
    lamps = _lamps_in_reach(scene, centre, reach_m).astype(np.float32)
    total = np.zeros(len(points), np.float32)
    if len(lamps) == 0 or len(points) == 0:
        return total[:, None] * LAMP_COLOUR
    px, py, pz = (np.ascontiguousarray(points[:, i]) for i in range(3))
    nx, ny, nz = (np.ascontiguousarray(normals[:, i]) for i in range(3))
    offsets = [(lx - px, ly - py, lz - pz) for lx, ly, lz in lamps]  # point -> lamp
    d2 = np.stack([dx * dx + dy * dy + dz * dz for dx, dy, dz in offsets], 1)
    k = min(shadowed, len(lamps))
    kth = np.partition(d2, k - 1, axis=1)[:, k - 1] if k else None  # squared distance of the k-th nearest
    bounce_peak = np.float32(GROUND_BOUNCE_ALBEDO * _downward_flux(LAMP_PEAK_CD) / np.pi)
    h2 = np.float32(LAMP_MOUNTING_HEIGHT_M**2)
    for i, (dx, dy, dz) in enumerate(offsets):
        dist = np.sqrt(d2[:, i])
        cos_surface = np.maximum((nx * dx + ny * dy + nz * dz) / dist, 0.0)
        e = lamp_intensity(dz / dist) * cos_surface / (d2[:, i] + np.float32(_NEAR_M2))
        bounce = _ground_bounce(dx, dy, dz - np.float32(LAMP_MOUNTING_HEIGHT_M), nx, ny, nz, bounce_peak, h2)
        if kth is not None:
            # The bounced light shares the lamp's visibility where the lamp is in view of the surface (what
            # hides a lamp hides the ground under it); surfaces facing away from the lamp see the bounce freely.
            test = np.flatnonzero((d2[:, i] <= kth) & (e > 0))
            if len(test):
                vis = point_light_visibility(scene, points[test], normals[test], lamps[i])
                e[test] *= vis
                bounce[test] *= vis
        total += (e + bounce).astype(np.float32)
    return total[:, None] * LAMP_COLOUR


def _ground_bounce(dx, dy, dz, nx, ny, nz, peak_cd, soft_m2):
    """Illuminance from the lit ground under a lamp (offsets point -> lamp foot): an upward Lambertian source
    ``peak cos(theta)`` whose inverse square is softened over the lit disc (``d^2 + soft_m2``)."""
    d2 = dx * dx + dy * dy + dz * dz
    inv = np.float32(1.0) / np.sqrt(np.maximum(d2, np.float32(1e-6)))
    up = np.maximum(-dz * inv, 0.0)  # the point is above the foot: cos of the emission angle from vertical
    cos_surface = np.maximum((nx * dx + ny * dy + nz * dz) * inv, 0.0)
    return (peak_cd * up * cos_surface / (d2 + soft_m2)).astype(np.float32)


def low_beam_intensity(dirs_local: np.ndarray) -> np.ndarray:
    """Intensity (cd) of one low-beam headlight towards unit directions in the car frame (x forward,
    y left, z up)."""
    fwd = dirs_local[..., 0]
    h = np.arctan2(dirs_local[..., 1], np.maximum(fwd, 1e-6))
    v = np.arcsin(np.clip(dirs_local[..., 2], -1.0, 1.0))
    lateral = np.exp(-((h / HEADLIGHT_SPREAD_RAD) ** 2))
    vertical = np.exp(-((np.maximum(HEADLIGHT_AIM_RAD - v, 0.0) / HEADLIGHT_DROP_RAD) ** 2))
    above = _smoothstep(HEADLIGHT_CUTOFF_RAD - 0.012, HEADLIGHT_CUTOFF_RAD + 0.012, v)
    vertical = vertical * (1 - above) + HEADLIGHT_GLARE_FRACTION * above
    return np.where(fwd > 0, HEADLIGHT_PEAK_CD * lateral * vertical, 0.0)


def _car_frame(forward: np.ndarray) -> np.ndarray:
    """Rows: the car's forward, left and up axes in the world (forward made horizontal)."""
    f = np.array([forward[0], forward[1], 0.0])
    f /= max(np.linalg.norm(f), 1e-9)
    return np.stack([f, np.array([-f[1], f[0], 0.0]), np.array([0.0, 0.0, 1.0])])


def beam_lux(points, normals, position, forward, lamps: float = 1.0) -> np.ndarray:
    """(N,3) illuminance from ``lamps`` low-beam headlights at ``position`` aimed along ``forward``."""
    frame = _car_frame(forward).astype(np.float32)
    pos = np.asarray(position, np.float32)
    vx, vy, vz = points[:, 0] - pos[0], points[:, 1] - pos[1], points[:, 2] - pos[2]  # light -> point
    d2 = vx * vx + vy * vy + vz * vz
    inv = np.float32(1.0) / np.sqrt(d2)
    local = np.stack([(f[0] * vx + f[1] * vy + f[2] * vz) * inv for f in frame], -1)
    cos_surface = np.maximum(-(normals[:, 0] * vx + normals[:, 1] * vy + normals[:, 2] * vz) * inv, 0.0)
    e = np.float32(lamps) * low_beam_intensity(local) * cos_surface / (d2 + np.float32(_NEAR_M2))
    return e.astype(np.float32)[:, None] * HEADLIGHT_COLOUR


def vehicle_lights(scene, centre: np.ndarray, reach_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(front-centre positions (C,3), forward axes (C,3), half lengths (C,)) of the lit vehicles within
    ``reach_m``; the rear lights are ``2 * half length`` behind the front ones."""
    lights = np.asarray(scene.headlights, np.float64).reshape(-1, 3, 2)
    pos, fwd = lights[:, :, 0], lights[:, :, 1]
    half = getattr(scene, "vehicle_half_length", None)
    half = np.full(len(pos), W.CAR_HALF_LENGTH) if half is None else np.asarray(half, np.float64)
    near = np.linalg.norm(pos - centre, axis=1) < reach_m
    return pos[near], fwd[near], half[near]


def ego_headlights(t_world_ego: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    fwd = t_world_ego[:3, 0]
    return [(t_world_ego[:3, :3] @ np.asarray(p) + t_world_ego[:3, 3], fwd) for p in EGO_HEADLIGHTS]


def headlight_lux(scene, points, normals, centre, reach_m, t_world_ego) -> np.ndarray:
    """(N,3) illuminance from the lit vehicles' and the ego car's low beams."""
    total = np.zeros((len(points), 3), np.float32)
    for pos, fwd, _ in zip(*vehicle_lights(scene, centre, reach_m)):
        total += beam_lux(points, normals, pos, fwd, lamps=2.0)
    if t_world_ego is not None:
        for pos, fwd in ego_headlights(t_world_ego):
            total += beam_lux(points, normals, pos, fwd)
    return total


# --- emitters -------------------------------------------------------------------------------------------


def surface_emission(lighting: Lighting, surf) -> np.ndarray:
    """(N,3) radiance emitted by lit windows, lamp housings and car lamp lenses."""
    out = (WINDOW_CD_M2 * surf.window_light)[:, None] * WINDOW_COLOUR
    if lighting.street_lamps:
        out = out + (LAMP_HOUSING_CD_M2 * surf.lamp_head)[:, None] * LAMP_COLOUR
    if lighting.vehicle_lights:
        out = out + (HEADLAMP_LENS_CD_M2 * surf.head_lamp)[:, None] * HEADLIGHT_COLOUR
        out = out + (TAIL_LAMP_CD_M2 * surf.tail_lamp)[:, None] * TAIL_COLOUR
    return out.astype(np.float32)


@dataclass(frozen=True)
class PointEmitters:
    """Small bright sources seen from one viewpoint: ``position`` (M,3), ``intensity`` (M,3) in cd towards
    the viewpoint, ``radius`` (M,) of the emitting disc in metres."""

    position: np.ndarray
    intensity: np.ndarray
    radius: np.ndarray

    def __len__(self) -> int:
        return len(self.radius)


def point_emitters(scene, lighting: Lighting, viewpoint: np.ndarray, reach_m: float) -> PointEmitters:
    """Lamp bulbs, headlights and tail lights with their intensity towards ``viewpoint``."""
    pos, inten, rad = [np.zeros((0, 3))], [np.zeros((0, 3), np.float32)], [np.zeros(0)]
    if lighting.street_lamps:
        lamps = _lamps_in_reach(scene, viewpoint, reach_m)
        to_view = viewpoint - lamps
        cos_nadir = -to_view[:, 2] / np.maximum(np.linalg.norm(to_view, axis=1), 1e-6)
        pos.append(lamps)
        inten.append(lamp_intensity(cos_nadir)[:, None].astype(np.float32) * LAMP_COLOUR)
        rad.append(np.full(len(lamps), LAMP_BULB_RADIUS_M))
    if lighting.vehicle_lights:
        for front, fwd, half_length in zip(*vehicle_lights(scene, viewpoint, reach_m)):
            frame = _car_frame(fwd)
            rear = front - 2 * half_length * frame[0]
            for side in (1.0, -1.0):
                for lamp, is_head in ((front, True), (rear, False)):
                    p = lamp + side * HEADLIGHT_LATERAL_M * frame[1]
                    to_view = viewpoint - p
                    unit = frame @ (to_view / max(np.linalg.norm(to_view), 1e-6))
                    if is_head:
                        i = low_beam_intensity(unit[None])[0] * HEADLIGHT_COLOUR
                        r = HEADLIGHT_RADIUS_M
                    else:
                        i = TAIL_LIGHT_CD * np.sqrt(max(-unit[0], 0.0)) * TAIL_COLOUR
                        r = TAIL_LIGHT_RADIUS_M
                    pos.append(p[None])
                    inten.append(np.asarray(i, np.float32)[None])
                    rad.append(np.array([r]))
    return PointEmitters(np.concatenate(pos), np.concatenate(inten).astype(np.float32), np.concatenate(rad))
