"""Rain and the air: wet ground reflections, falling drops, spray behind vehicles, haze.

* **Wet ground**: a water film over the asphalt reflects with the Fresnel factor of water (Schlick's form,
  ``F = F0 + (1 - F0) (1 - cos theta)^5``, ``F0 = ((n - 1) / (n + 1))^2 = 0.02`` for ``n = 1.333``): weak when
  looking down at the road near the car, strong at grazing angles far ahead.  Only the part of the surface
  the film covers reflects (:data:`WATER_COVER`); the rest is the darkened wet diffuse surface.  In puddles
  (a noise field on the road, :data:`PUDDLE_THRESHOLD`) the film covers everything and is flat (a sharp
  mirror, ripples aside); elsewhere the film follows the asphalt's texture and reflects glossily: microfacet
  tilts of :data:`WET_ROUGHNESS_RAD` spread the reflected ray by twice that angle in the plane of incidence
  and by ``cos theta`` of it across, so reflections of lamps and headlights stretch into vertical streaks.
  The reflected scene is traced exactly (the scene mirrored in the road plane) and blurred at reduced
  resolution with a normalised (mask-aware) anisotropic Gaussian.
* **Falling drops** (streaks): drops of at least 1 mm (Marshall-Palmer, 5 mm/h: ~150 per m^3) within
  :data:`STREAK_RANGE_M` of the lens, falling at their terminal speed relative to the moving camera.  Over the
  exposure ``T`` a drop draws a line; each pixel on it sees the drop for ``tau = diameter / speed`` only, so it
  blends ``alpha = min(1, tau / T)`` (times the drop's pixel coverage) of the drop's radiance: the mean
  radiance the drop refracts from its surroundings, plus the light of the ego headlights it scatters back.
  Short exposures (day) make faint dots, long ones (night) faint long lines, bright where headlights catch them.
* **Spray** behind vehicles: a Gaussian cloud of fine droplets behind each lit vehicle's rear, turbulent
  (modulated by noise that evolves with the drive clock); its optical depth along each pixel's ray is
  integrated in closed form up to the pixel's GT depth (depth-tested), and it scatters the ambient light.
* **Haze**: ``L = L0 exp(-d / D) + L_air (1 - exp(-d / D))`` with the extinction length ``D`` of the condition.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.special import erf

from pipeline.synthetic import world as W
from pipeline.synthetic.noise import fbm, value_noise

WATER_F0 = ((1.333 - 1.0) / (1.333 + 1.0)) ** 2
WATER_COVER = {W.ASPHALT: 0.35, W.PAVEMENT: 0.2}  # film fraction outside puddles
WET_DARKENING = 0.55  # albedo factor of soaked ground (light trapped in the water-filled pores)
PUDDLE_THRESHOLD = (0.56, 0.66)  # smoothstep of the puddle noise (~15 % of the road)
WET_ROUGHNESS_RAD = 0.02
PUDDLE_ROUGHNESS_RAD = 0.0015  # ripples from the rain
GLOSSY_ACROSS = 0.25  # ~cos theta of the grazing incidence: spread across / along the plane of incidence
RAIN_DROPS_PER_M3 = 150.0
STREAK_RANGE_M = (0.4, 3.0)
DROP_DIAMETER_MM = (1.0, 4.0)
MARSHALL_PALMER_LAMBDA_PER_MM = 2.9  # size distribution exp(-lambda D) at 5 mm/h
WIND_MPS = np.array([1.2, 0.4, 0.0])
DROP_BACKSCATTER = 0.1  # fraction of the light on a drop sent back towards the camera (per pi sr)
SPRAY_SIGMA_M = (1.6, 0.9, 0.6)  # along, across, up: Gaussian extent of the cloud
SPRAY_OFFSET_M = 1.6  # cloud centre behind the rear bumper
SPRAY_BELOW_LIGHTS_M = 0.45  # ... and this far below the lamps (~0.3 m above the road)
SPRAY_PEAK_DENSITY = 0.9  # extinction (1/m) at the cloud centre
SPRAY_ALBEDO = 0.9


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def haze(radiance: np.ndarray, distance: np.ndarray, haze_distance_m: float, air: np.ndarray) -> np.ndarray:
    w = (1.0 - np.exp(-distance / haze_distance_m))[:, None].astype(np.float32)
    return radiance * (1 - w) + w * air


def fresnel_water(cos_theta: np.ndarray) -> np.ndarray:
    """Schlick's approximation of the reflectance of water at incidence ``cos theta``."""
    return WATER_F0 + (1 - WATER_F0) * (1 - np.clip(cos_theta, 0.0, 1.0)) ** 5


def puddles(points: np.ndarray) -> np.ndarray:
    """Puddle fraction in [0, 1] at ground points (a function of the road position only)."""
    return _smoothstep(*PUDDLE_THRESHOLD, fbm(points[:, 0] * 0.35, points[:, 1] * 0.35, 51, 3))


def water_cover(material: np.ndarray, puddle: np.ndarray) -> np.ndarray:
    cover = np.zeros(len(material), np.float32)
    for mat, c in WATER_COVER.items():
        cover[material == mat] = c
    return np.where(material == W.ASPHALT, cover + (1 - cover) * puddle, cover)


def glossy_blur(refl: np.ndarray, wet: np.ndarray, sigma_px: float, downsample: int) -> np.ndarray:
    """Normalised anisotropic blur of the reflection image over the wet pixels (``sigma_px`` along the
    image vertical, :data:`GLOSSY_ACROSS` of it horizontally), computed at 1/``downsample`` resolution."""
    h, w = wet.shape
    ws, hs = max(4, w // downsample), max(4, h // downsample)
    weight = wet.astype(np.float32)
    small_r = cv2.resize(refl * weight[..., None], (ws, hs), interpolation=cv2.INTER_AREA)
    small_w = cv2.resize(weight, (ws, hs), interpolation=cv2.INTER_AREA)
    sy = max(0.3, sigma_px * hs / h)
    sx = max(0.3, GLOSSY_ACROSS * sigma_px * ws / w)
    small_r = cv2.GaussianBlur(small_r, (0, 0), sigmaX=sx, sigmaY=sy)
    small_w = cv2.GaussianBlur(small_w, (0, 0), sigmaX=sx, sigmaY=sy)
    num = cv2.resize(small_r, (w, h), interpolation=cv2.INTER_LINEAR)
    den = cv2.resize(small_w, (w, h), interpolation=cv2.INTER_LINEAR)
    return num / np.maximum(den, 1e-3)[..., None]


def combine_wet(diffuse, sharp, glossy, cos_theta, material, puddle):
    """Radiance of wet ground points and the share of it that is reflection."""
    spec = (fresnel_water(cos_theta) * water_cover(material, puddle))[:, None]
    reflected = puddle[:, None] * sharp + (1 - puddle[:, None]) * glossy
    out = (1 - spec) * diffuse + spec * reflected
    lum = np.array([0.2126, 0.7152, 0.0722], np.float32)
    share = (spec * reflected) @ lum / np.maximum(out @ lum, 1e-12)
    return out.astype(np.float32), share.astype(np.float32)


# --- falling drops -----------------------------------------------------------------------------------------


def _terminal_speed(diameter_mm: np.ndarray) -> np.ndarray:
    """Terminal fall speed (m/s) of rain drops (Atlas et al.)."""
    return np.maximum(9.65 - 10.3 * np.exp(-0.6 * diameter_mm), 0.5)


def rain_streaks(
    img: np.ndarray,
    k: np.ndarray,
    t_world_cam: np.ndarray,
    velocity_world: np.ndarray,
    exposure_s: float,
    headlights: list,
    beam,
    rng: np.random.Generator,
) -> np.ndarray:
    """The image with the falling drops near the lens drawn over it (``velocity_world``: the camera's)."""
    h, w = img.shape[:2]
    half_x, half_y = w / (2 * k[0, 0]), h / (2 * k[1, 1])  # tan of the half fields of view
    z0, z1 = STREAK_RANGE_M
    volume = 4 * half_x * half_y * (z1**3 - z0**3) / 3
    frac = np.exp(-MARSHALL_PALMER_LAMBDA_PER_MM * (DROP_DIAMETER_MM[0] - 1.0))
    n = int(rng.poisson(RAIN_DROPS_PER_M3 * frac * volume))
    # Uniform in the viewing frustum: z with density ~ z^2.
    z = np.cbrt(z0**3 + rng.uniform(size=n) * (z1**3 - z0**3))
    x, y = rng.uniform(-1, 1, n) * half_x * z, rng.uniform(-1, 1, n) * half_y * z
    diameter = DROP_DIAMETER_MM[0] + rng.exponential(1 / MARSHALL_PALMER_LAMBDA_PER_MM, n)
    diameter = np.minimum(diameter, DROP_DIAMETER_MM[1])
    r_cw = t_world_cam[:3, :3].T
    fall = np.zeros((n, 3))
    fall[:, 2] = -_terminal_speed(diameter)
    rel_cam = (fall + WIND_MPS - velocity_world) @ r_cw.T  # drop velocity relative to the camera, camera frame
    p_cam = np.stack([x, y, z], -1)
    speed = np.linalg.norm(rel_cam, axis=1)
    tau = diameter * 1e-3 / np.maximum(speed, 1e-3)
    alpha = np.minimum(1.0, tau / max(exposure_s, 1e-9)) * np.minimum(1.0, k[0, 0] * diameter * 1e-3 / z)
    env = img.reshape(-1, img.shape[-1]).mean(0)
    p_world = p_cam @ t_world_cam[:3, :3].T + t_world_cam[:3, 3]
    lit = np.zeros((n, 3), np.float32)
    for pos, fwd in headlights:
        lit += beam(p_world.astype(np.float32), -_unit(p_world - pos).astype(np.float32), pos, fwd)
    radiance = env[None] + DROP_BACKSCATTER * lit / np.pi
    a = p_cam - 0.5 * exposure_s * rel_cam
    b = p_cam + 0.5 * exposure_s * rel_cam
    ok = (a[:, 2] > 0.05) & (b[:, 2] > 0.05) & (alpha > 1e-4)
    ends = np.stack([a[ok], b[ok]], 1)
    u = k[0, 0] * ends[..., 0] / ends[..., 2] + k[0, 2]
    v = k[1, 1] * ends[..., 1] / ends[..., 2] + k[1, 2]
    segments = np.stack([u, v], -1)
    fixed = np.round(segments * 16).astype(np.int32)  # cv2 sub-pixel coordinates (shift 4)
    cover = _draw_binned(np.zeros((h, w), np.float32), fixed, alpha[ok][:, None])
    light = _draw_binned(np.zeros((h, w, 3), np.float32), fixed, alpha[ok][:, None] * radiance[ok])
    return img * (1 - cover[..., None]) + light


def _draw_binned(layer: np.ndarray, segments: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Anti-aliased line segments drawn with their values (N,C), grouped in half-octave bins of the value's
    magnitude (one draw call per bin, each bin's mean value)."""
    magnitude = values.max(1)
    bins = np.floor(2 * np.log2(np.maximum(magnitude, 1e-30))).astype(np.int64)
    for b in np.unique(bins):
        sel = bins == b
        colour = values[sel].mean(0)
        cv2.polylines(layer, segments[sel], False, float(colour[0]) if layer.ndim == 2 else tuple(map(float, colour)),
                      1, cv2.LINE_AA, 4)
    return layer


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


# --- spray -------------------------------------------------------------------------------------------------


def spray(img, depth, k, t_world_cam, vehicles, illuminance, own_lux: np.ndarray, time_s: float) -> np.ndarray:
    """The image seen through the spray clouds behind ``vehicles`` ((front positions, forward axes, half
    lengths));
    ``illuminance(points (M,3)) -> (M,3)`` lux is the light falling on a cloud from the scene, ``own_lux``
    that of the vehicle's own tail lights; the cloud scatters it isotropically."""
    h, w = depth.shape
    origin = t_world_cam[:3, 3]
    t_cam_world = np.linalg.inv(t_world_cam)
    sig = np.asarray(SPRAY_SIGMA_M)
    out = img
    for i, (front, fwd, half_length) in enumerate(zip(*vehicles)):
        f = np.array([fwd[0], fwd[1], 0.0]) / max(np.hypot(fwd[0], fwd[1]), 1e-9)
        axes = np.stack([f, [-f[1], f[0], 0.0], [0.0, 0.0, 1.0]])  # rows: along, across, up
        centre = front - (2 * half_length + SPRAY_OFFSET_M) * f
        centre[2] -= SPRAY_BELOW_LIGHTS_M  # hugging the road behind the wheels
        box = _screen_box(centre, axes, 3 * sig, t_cam_world, k, w, h)
        if box is None:
            continue
        x0, x1, y0, y1 = box
        u, v = np.meshgrid(np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
        d_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)
        # Ray o + s d_cam (s = z-depth) in the cloud's normalised frame: q(s) = q0 + s dq.
        q0 = axes @ (origin - centre) / sig
        dq = (d_cam @ t_world_cam[:3, :3].T @ axes.T) / sig
        a = (dq * dq).sum(-1)
        bq = (dq * q0).sum(-1)
        c = q0 @ q0
        s_end = np.where(depth[y0:y1, x0:x1] > 0, depth[y0:y1, x0:x1], 1e4)
        # Integral of exp(-|q(s)|^2 / 2) ds from 0 to s_end in closed form.
        root = np.sqrt(a / 2)
        peak = np.exp(-(c - bq * bq / a) / 2)
        integral = peak * np.sqrt(np.pi / (2 * a)) * (erf(root * (s_end + bq / a)) - erf(root * (bq / a)))
        # The s integral is along z-depth; the path length scales it by |d_cam|.
        optical = SPRAY_PEAK_DENSITY * integral * np.linalg.norm(d_cam, axis=-1)
        turbulence = 0.4 + 1.2 * value_noise(u * (60.0 / w) + 7.3 * i, v * (60.0 / w) + 1.7 * time_s, 61)
        trans = np.exp(-optical * turbulence).astype(np.float32)[..., None]
        if out is img:
            out = img.copy()
        glow = SPRAY_ALBEDO * (illuminance(centre[None].astype(np.float32))[0] + own_lux) / np.pi
        out[y0:y1, x0:x1] = out[y0:y1, x0:x1] * trans + (1 - trans) * glow.astype(np.float32)
    return out


def _screen_box(centre, axes, half, t_cam_world, k, w, h):
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    world = centre + corners @ axes
    pc = world @ t_cam_world[:3, :3].T + t_cam_world[:3, 3]
    if (pc[:, 2] <= 0.1).any():
        return None if (pc[:, 2] <= 0.1).all() else (0, w, 0, h)
    u = k[0, 0] * pc[:, 0] / pc[:, 2] + k[0, 2]
    v = k[1, 1] * pc[:, 1] / pc[:, 2] + k[1, 2]
    x0, x1 = int(np.clip(np.floor(u.min()), 0, w)), int(np.clip(np.ceil(u.max()) + 1, 0, w))
    y0, y1 = int(np.clip(np.floor(v.min()), 0, h)), int(np.clip(np.ceil(v.max()) + 1, 0, h))
    return (x0, x1, y0, y1) if x1 > x0 and y1 > y0 else None
