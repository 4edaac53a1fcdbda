"""Rendering of the synthetic world under three conditions, from one world model.

* ``day-clear``: sun (Lambert) + sky ambient.  View-independent, so photometric constancy holds.
* ``night``: very low ambient, street lamps (point lights), the ego car's headlights (spot lights
  that move with the camera, so the appearance of a surface changes from frame to frame as at real
  night), lit windows and car lamps, bloom/glow, lens flare and sensor noise.
* ``day-rain``: overcast ambient, a darker wet road that mirrors the scene (traced exactly with the
  scene reflected in the road plane), rain streaks, water droplets on the lens, slight blur.

Geometry is rendered at ``render_scale`` of the native size and upsampled (images bilinearly; depth
through inverse depth, which is exact inside planar facets, and nearest at discontinuities); lens and
sensor effects are then added at native resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.synthetic import world as W
from pipeline.synthetic.noise import fbm
from pipeline.synthetic.raytrace import GROUND, SKY, trace_camera
from pipeline.synthetic.surfaces import Surface, surfaces

CONDITIONS = ("day-clear", "night", "day-rain", "night-rain")  # night-rain: nuScenes rainy nights (condition night)
MAX_VIEW_DISTANCE_M = 160.0


@dataclass(frozen=True)
class Look:
    """Lighting constants of one condition (display-referred intensities)."""

    ambient: float
    ambient_tint: tuple[float, float, float]
    sun: float
    haze_distance_m: float
    haze_colour: tuple[float, float, float]


LOOKS = {
    "day-clear": Look(0.50, (0.92, 0.96, 1.0), 0.62, 900.0, (0.78, 0.83, 0.90)),
    "night": Look(0.030, (0.55, 0.65, 1.0), 0.0, 260.0, (0.02, 0.02, 0.03)),
    "day-rain": Look(0.66, (0.90, 0.93, 0.97), 0.0, 170.0, (0.60, 0.62, 0.64)),
}
SUN_DIRECTION = np.array([np.cos(0.66) * np.cos(0.9), np.cos(0.66) * np.sin(0.9), np.sin(0.66)])
SUN_COLOUR = np.array([1.0, 0.95, 0.86], np.float32)
LAMP_INTENSITY, LAMP_COLOUR = 24.0, np.array([1.0, 0.76, 0.48], np.float32)
HEADLIGHT_INTENSITY, HEADLIGHT_COLOUR = 70.0, np.array([1.0, 0.97, 0.90], np.float32)
# Ego headlights in the ego frame (x forward, y left, z up), beam pitched down slightly.
HEADLIGHT_POSITIONS = ((1.6, 0.72, 0.65), (1.6, -0.72, 0.65))
HEADLIGHT_PITCH_RAD = 0.045
HEADLIGHT_CONE_COS = (np.cos(np.radians(30.0)), np.cos(np.radians(9.0)))  # outer, inner
WET_DARKENING = 0.55
SENSOR_READ_NOISE, SENSOR_SHOT_NOISE = 0.014, 0.028


def scaled_intrinsics(k: np.ndarray, scale: float) -> np.ndarray:
    """K of an image resized by ``scale`` with pixel centres aligned (OpenCV resize convention)."""
    ks = np.array(k, dtype=np.float64).copy()
    ks[0, 0] *= scale
    ks[1, 1] *= scale
    ks[0, 2] = (k[0, 2] + 0.5) * scale - 0.5
    ks[1, 2] = (k[1, 2] + 0.5) * scale - 0.5
    return ks


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def sky_colour(condition: str, dirs: np.ndarray) -> np.ndarray:
    """Sky radiance as a function of direction only (infinitely far)."""
    up = np.clip(dirs[:, 2], -0.2, 1.0)
    e = np.sqrt(np.clip(up, 0.0, 1.0))[:, None]
    dz = np.maximum(up, 0.03)
    cx, cy = dirs[:, 0] / dz, dirs[:, 1] / dz
    if condition == "day-clear":
        base = (1 - e) * np.array([0.80, 0.85, 0.93]) + e * np.array([0.32, 0.52, 0.86])
        cloud = _smoothstep(0.5, 0.75, fbm(cx * 0.9, cy * 0.9, 41, 5))[:, None]
        return (base * (1 - 0.8 * cloud) + 0.95 * 0.8 * cloud).astype(np.float32)
    if condition == "night":
        glow = np.exp(-np.clip(up, 0, 1) * 7.0)[:, None] * np.array([0.07, 0.045, 0.02])
        return (np.array([0.008, 0.010, 0.025]) + glow).astype(np.float32)
    grey = 0.64 + 0.10 * (fbm(cx * 0.5, cy * 0.5, 42, 4) - 0.5)
    return np.stack([grey, grey * 1.01, grey * 1.03], -1).astype(np.float32)


def shade(condition: str, surf: Surface, scene: W.Scene, t_world_ego: np.ndarray | None) -> np.ndarray:
    """Radiance of the surface points under ``condition`` (view-independent terms only)."""
    look = LOOKS[condition]
    n = surf.normal
    albedo = surf.albedo.copy()
    if condition == "day-rain":
        wet = np.isin(surf.material, (W.ASPHALT, W.PAVEMENT, W.KERB))
        albedo[wet] *= WET_DARKENING
    ambient = look.ambient * (0.78 + 0.22 * n[:, 2])[:, None] * np.asarray(look.ambient_tint, np.float32)
    light = ambient.astype(np.float32)
    if look.sun > 0:
        light += look.sun * np.clip(n @ SUN_DIRECTION.astype(np.float32), 0, None)[:, None] * SUN_COLOUR
    if condition == "night":
        light += _lamp_light(surf, scene) + _headlight_light(surf, t_world_ego)
    colour = albedo * light
    if condition == "night":
        colour += surf.lamp_head[:, None] * np.array([1.7, 1.5, 1.1], np.float32)
        colour += surf.window_light[:, None] * np.array([0.85, 0.62, 0.32], np.float32)
        colour += 1.6 * surf.car_light
    return colour


def _lamp_light(surf: Surface, scene: W.Scene) -> np.ndarray:
    out = np.zeros((len(surf.point), 3), np.float32)
    if len(scene.lamps) == 0 or len(surf.point) == 0:
        return out
    centre = surf.point.mean(0)
    near = scene.lamps[np.linalg.norm(scene.lamps - centre, axis=1) < 120.0]
    acc = np.zeros(len(surf.point), np.float32)
    for lamp in near.astype(np.float32):
        vec = lamp - surf.point
        dist2 = (vec * vec).sum(1)
        dist = np.sqrt(dist2)
        ndotl = np.clip((surf.normal * vec).sum(1) / dist, 0, None)
        downward = np.clip(vec[:, 2] / dist, 0, 1)  # lamps shine downwards
        acc += LAMP_INTENSITY * ndotl * (0.25 + 0.75 * downward) / (dist2 + 1.0)
    return acc[:, None] * LAMP_COLOUR


def _headlight_light(surf: Surface, t_world_ego: np.ndarray | None) -> np.ndarray:
    out = np.zeros((len(surf.point), 3), np.float32)
    if t_world_ego is None:
        return out
    rot = t_world_ego[:3, :3]
    axis_ego = np.array([np.cos(HEADLIGHT_PITCH_RAD), 0.0, -np.sin(HEADLIGHT_PITCH_RAD)])
    axis = (rot @ axis_ego).astype(np.float32)
    acc = np.zeros(len(surf.point), np.float32)
    for pos in HEADLIGHT_POSITIONS:
        lamp = (t_world_ego[:3, :3] @ np.asarray(pos) + t_world_ego[:3, 3]).astype(np.float32)
        vec = lamp - surf.point
        dist2 = (vec * vec).sum(1)
        dist = np.sqrt(dist2)
        ndotl = np.clip((surf.normal * vec).sum(1) / dist, 0, None)
        cos_beam = -(vec @ axis) / dist
        spot = _smoothstep(HEADLIGHT_CONE_COS[0], HEADLIGHT_CONE_COS[1], cos_beam)
        acc += HEADLIGHT_INTENSITY * ndotl * spot / (dist2 + 1.0)
    return acc[:, None] * HEADLIGHT_COLOUR


def _haze(condition: str, colour: np.ndarray, distance: np.ndarray) -> np.ndarray:
    look = LOOKS[condition]
    w = (1.0 - np.exp(-distance / look.haze_distance_m))[:, None].astype(np.float32)
    return colour * (1 - w) + w * np.asarray(look.haze_colour, np.float32)


def _upsample_depth(depth: np.ndarray, width: int, height: int) -> np.ndarray:
    """Inverse-depth bilinear upsampling (exact on planes), nearest across discontinuities."""
    if depth.shape == (height, width):
        return depth
    disp = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0).astype(np.float32)
    lin = cv2.resize(disp, (width, height), interpolation=cv2.INTER_LINEAR)
    near = cv2.resize(disp, (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    lo = cv2.resize(cv2.erode(disp, np.ones((3, 3), np.uint8)), (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    hi = cv2.resize(cv2.dilate(disp, np.ones((3, 3), np.uint8)), (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    # Use the interpolated value only where the neighbourhood is one smooth surface.
    smooth = (lo > 0) & (hi - lo <= 0.02 * hi)
    out = np.where(smooth, lin, near)
    return np.where(out > 0, 1.0 / np.maximum(out, 1e-9), 0.0).astype(np.float32)


@dataclass
class Render:
    rgb: np.ndarray  # (H,W,3) float32 in [0,1], native size, with lens/sensor effects
    depth: np.ndarray  # (H,W) float32 z-depth (m), 0 = no surface (sky)


def render_view(
    scene: W.Scene,
    k: np.ndarray,
    t_world_cam: np.ndarray,
    width: int,
    height: int,
    condition: str,
    frame_seed: int,
    t_world_ego: np.ndarray | None = None,
    render_scale: float = 1.0,
    effects: bool = True,
    *,
    pose_at=None,
    lens_seed: int | None = None,
    time_s: float = 0.0,
) -> Render:
    """Render one camera view.  ``t_world_cam`` maps camera points (x right, y down, z forward) to
    the world; ``k`` is the native-resolution pinhole matrix of the undistorted image.

    ``pose_at(dt)`` gives ``T_world_cam`` ``dt`` seconds after the frame's time (for motion blur over
    the exposure); ``lens_seed`` and ``time_s`` (seconds on the drive's own clock) make lens state such
    as rain drops persist across the frames of one drive."""
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {CONDITIONS}")
    ws, hs = max(1, round(width * render_scale)), max(1, round(height * render_scale))
    ks = scaled_intrinsics(k, ws / width)
    dirs, hits = trace_camera(scene, ks, t_world_cam, ws, hs, MAX_VIEW_DISTANCE_M)
    origin = t_world_cam[:3, 3].astype(np.float32)
    mask = hits.kind != SKY
    t = hits.t
    points = origin + t[mask][:, None] * dirs[mask]
    surf = surfaces(scene, points, hits, mask)
    colour = shade(condition, surf, scene, t_world_ego)
    if condition == "day-rain":
        colour = _add_reflections(scene, ks, t_world_cam, ws, hs, hits, mask, surf, colour, t_world_ego)
    colour = _haze(condition, colour, t[mask])
    img = np.empty((hs, ws, 3), np.float32)
    img[mask] = colour
    img[~mask] = sky_colour(condition, dirs[~mask])
    forward = t_world_cam[:3, 2].astype(np.float32)
    depth = np.where(mask, t * (dirs @ forward), 0.0).astype(np.float32)
    if (ws, hs) != (width, height):
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)
        depth = _upsample_depth(depth, width, height)
    if effects:
        rng = np.random.default_rng(frame_seed)
        if condition == "night":
            img = _night_effects(img, depth, scene, k, t_world_cam, rng)
        elif condition == "day-rain":
            img = _rain_effects(img, rng)
    return Render(np.clip(img, 0.0, 1.0), depth)


def _add_reflections(scene, ks, t_world_cam, ws, hs, hits, mask, surf, colour, t_world_ego):
    """Wet road: mirror what the road plane reflects (exact: the scene reflected in z = 0)."""
    wet = np.zeros(hits.kind.shape, bool)
    wet[mask] = np.isin(surf.material, (W.ASPHALT, W.PAVEMENT)) & (hits.kind[mask] == GROUND)
    if not wet.any():
        return colour
    t_min = np.where(wet, hits.t, np.inf).astype(np.float32)
    dirs, rhits = trace_camera(
        scene, ks, t_world_cam, ws, hs, MAX_VIEW_DISTANCE_M, include_ground=False, t_min=t_min, mirrored=True
    )
    origin = t_world_cam[:3, 3].astype(np.float32)
    refl = np.zeros((hs, ws, 3), np.float32)
    rmask = wet & (rhits.kind != SKY)
    if rmask.any():
        pts = origin + rhits.t[rmask][:, None] * dirs[rmask]
        rsurf = surfaces(scene, pts, rhits, rmask, mirrored=True)
        refl[rmask] = _haze("day-rain", shade("day-rain", rsurf, scene, t_world_ego), rhits.t[rmask])
    smask = wet & (rhits.kind == SKY)
    if smask.any():
        d = dirs[smask].copy()
        d[:, 2] *= -1
        refl[smask] = sky_colour("day-rain", d)
    refl = cv2.GaussianBlur(refl, (0, 0), 0.8)  # ripples blur the mirror image
    p = surf.point
    puddle = _smoothstep(0.45, 0.7, fbm(p[:, 0] * 0.35, p[:, 1] * 0.35, 51, 3))
    fresnel = np.where(surf.material == W.ASPHALT, 0.28 + 0.42 * puddle, 0.12)[:, None]
    wet_m = wet[mask]
    out = colour.copy()
    out[wet_m] = colour[wet_m] * (1 - fresnel[wet_m]) + fresnel[wet_m] * refl[wet][:, :]
    return out


def _light_sources(scene: W.Scene) -> np.ndarray:
    lights = [scene.lamps]
    if len(scene.headlights):
        lights.append(scene.headlights[:, :, 0])
    return np.concatenate(lights, 0) if lights else np.zeros((0, 3))


def _night_effects(img, depth, scene, k, t_world_cam, rng) -> np.ndarray:
    h, w = depth.shape
    t_cam_world = np.linalg.inv(t_world_cam)
    lights = _light_sources(scene)
    pc = lights @ t_cam_world[:3, :3].T + t_cam_world[:3, 3]
    glow = np.zeros_like(img)
    visible = []
    for p in pc:
        if p[2] < 1.0 or p[2] > 120.0:
            continue
        u, v = k[0, 0] * p[0] / p[2] + k[0, 2], k[1, 1] * p[1] / p[2] + k[1, 2]
        if not (0 <= u < w and 0 <= v < h):
            continue
        dz = depth[int(v), int(u)]
        if 0 < dz < p[2] - 0.6:  # occluded
            continue
        visible.append((u, v, p[2]))
        radius = float(np.clip(0.06 * w * 8.0 / p[2], 4.0, 0.12 * w))
        x0, x1 = int(max(0, u - 3 * radius)), int(min(w, u + 3 * radius + 1))
        y0, y1 = int(max(0, v - 3 * radius)), int(min(h, v + 3 * radius + 1))
        yy, xx = np.mgrid[y0:y1, x0:x1]
        r2 = ((xx - u) ** 2 + (yy - v) ** 2) / radius**2
        glow[y0:y1, x0:x1] += (0.55 * np.exp(-r2 * 2.0))[..., None] * np.array([1.0, 0.82, 0.6], np.float32)
    img = img + glow
    # Bloom, computed at quarter resolution (it is a wide, smooth halo).
    bright = cv2.resize(np.clip(img - 0.75, 0, None), (w // 4, h // 4), interpolation=cv2.INTER_AREA)
    halo = 0.8 * cv2.GaussianBlur(bright, (0, 0), w / 360.0) + 0.5 * cv2.GaussianBlur(bright, (0, 0), w / 1280.0)
    img = img + cv2.resize(halo, (w, h), interpolation=cv2.INTER_LINEAR)
    # Lens flare: ghosts of the nearest visible lights mirrored through the image centre, and a
    # horizontal streak; they move with the camera, not with the scene.
    flare = np.zeros_like(img)
    c = np.array([w / 2.0, h / 2.0])
    tints = ((0.5, 0.7, 1.0), (1.0, 0.6, 0.3), (0.6, 1.0, 0.6), (0.8, 0.5, 1.0))
    for u, v, z in sorted(visible, key=lambda x: x[2])[:4]:
        s = float(np.clip(10.0 / z, 0.15, 1.0))
        p = np.array([u, v])
        for f, r, tint in zip((0.6, 1.0, 1.4, 1.8), (0.015, 0.035, 0.022, 0.05), tints):
            q = p + (c - p) * f
            cv2.circle(
                flare, (int(q[0]), int(q[1])), max(2, int(r * w)), tuple(0.05 * s * np.asarray(tint)), -1, cv2.LINE_AA
            )
        cv2.line(
            flare,
            (int(max(0, u - 0.15 * w)), int(v)),
            (int(min(w - 1, u + 0.15 * w)), int(v)),
            (0.15 * s, 0.12 * s, 0.1 * s),
            max(1, int(0.002 * w)),
            cv2.LINE_AA,
        )
    img = img + cv2.GaussianBlur(flare, (0, 0), max(1.0, w / 600.0))
    # Sensor noise: read noise plus signal-dependent shot noise (high gain at night).
    noise = rng.standard_normal(img.shape, dtype=np.float32)
    img = img + noise * (SENSOR_READ_NOISE + SENSOR_SHOT_NOISE * np.sqrt(np.clip(img, 0, None)))
    return img


def _rain_effects(img, rng) -> np.ndarray:
    h, w = img.shape[:2]
    # Rain streaks: short bright slanted lines (motion-blurred drops), drawn on a layer.
    layer = np.zeros((h, w), np.float32)
    n_streaks = int(900 * (w * h) / (1280 * 960))
    angle = 1.40 + rng.normal(0, 0.04)
    for _ in range(n_streaks):
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        length = rng.uniform(0.012, 0.045) * h
        a = angle + rng.normal(0, 0.03)
        x2, y2 = x + length * np.cos(a), y + length * np.sin(a)
        cv2.line(layer, (int(x), int(y)), (int(x2), int(y2)), float(rng.uniform(0.5, 1.0)), 1, cv2.LINE_AA)
    layer = cv2.GaussianBlur(layer, (0, 0), 0.8)[..., None]
    img = img * (1 - 0.25 * layer) + 0.25 * layer * 0.9
    img = cv2.GaussianBlur(img, (0, 0), max(0.5, w / 1600.0))
    # Droplets on the lens: each shows a blurred, inverted and shrunken view of what is behind it.
    out = img.copy()
    for _ in range(int(rng.integers(8, 16))):
        r = rng.uniform(0.008, 0.03) * w
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        x0, x1 = int(max(0, cx - r - 2)), int(min(w, cx + r + 3))
        y0, y1 = int(max(0, cy - r - 2)), int(min(h, cy + r + 3))
        if x1 <= x0 or y1 <= y0:
            continue
        yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        dx, dy = xx - cx, yy - cy
        rr = np.sqrt(dx * dx + dy * dy) / r
        map_x = np.clip(cx - 0.55 * dx, 0, w - 1).astype(np.float32)
        map_y = np.clip(cy - 0.55 * dy - 0.3 * r, 0, h - 1).astype(np.float32)
        inside = cv2.GaussianBlur(cv2.remap(img, map_x, map_y, cv2.INTER_LINEAR), (0, 0), 1.2)
        alpha = _smoothstep(1.0, 0.85, rr)[..., None]
        rim = (np.exp(-((rr - 0.95) ** 2) / 0.004) * 0.25)[..., None]
        patch = out[y0:y1, x0:x1]
        out[y0:y1, x0:x1] = patch * (1 - alpha) + alpha * (inside * 1.05 + 0.03) - rim * alpha
    return out
