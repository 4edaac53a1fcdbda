"""Rendering of the synthetic world under four conditions, from one world model and one camera model.

The image is formed as a camera forms it, in physical units:

1. **Scene radiance** (linear HDR, cd/m^2): exact ray casting (:mod:`raytrace`), surface attributes
   (:mod:`surfaces`), light from the sun, the sky, street lamps and headlights with shadow rays
   (:mod:`lighting`, :mod:`shadows`), emitters (lamp bulbs, headlights, tail lights, lit windows), wet-ground
   reflections, spray and haze (:mod:`weather`).
2. **Optics**: motion blur along the exact ego-motion flow over the exposure (:mod:`motion`), falling rain
   drops, drops on the lens, glare and ghosts (:mod:`optics`).
3. **Sensor** (:mod:`sensor`): auto-exposure, photo-electrons, shot and read noise, gain, saturation,
   quantisation and the display transfer to 8 bits.

Conditions (:data:`lighting.LIGHTING`): ``day-clear`` (sun with shadows, blue sky), ``night`` (sodium street
lamps, headlights, lit windows, sky glow), ``day-rain`` (overcast, wet ground, rain, headlights on) and
``night-rain`` (night lighting with wet ground and rain: nuScenes' rainy nights).  The same sensor and lens
serve every condition: what changes is the light, so the exposure (and with it motion blur and noise)
follows from the scene.

Geometry and light are computed at ``render_scale`` of the native size; the radiance image is upsampled
bilinearly and depth through inverse depth (exact inside planar facets, nearest at discontinuities) before
the sensor, so noise and quantisation are per native pixel.  The GT depth is that of the frame time (the
middle of the exposure).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from pipeline.config.synth import RenderConfig
from pipeline.synthetic import lighting as L
from pipeline.synthetic import world as W
from pipeline.synthetic.motion import motion_blur
from pipeline.synthetic.optics import apply_drops, draw_emitters, glare, lens_drops, project_emitters
from pipeline.synthetic.raytrace import GROUND, SKY, trace_camera
from pipeline.synthetic.sensor import (
    ADC_MAX,
    FULL_WELL_E,
    capture,
    display,
    electrons,
    incident_exposure,
    meter,
    snr,
)
from pipeline.synthetic.surfaces import Surface, surfaces
from pipeline.synthetic.weather import (
    PUDDLE_ROUGHNESS_RAD,
    WET_DARKENING,
    WET_ROUGHNESS_RAD,
    combine_wet,
    glossy_blur,
    haze,
    puddles,
    rain_streaks,
    spray,
)

CONDITIONS = tuple(L.LIGHTING)
MAX_VIEW_DISTANCE_M = 160.0
EMITTER_DEPTH_TOLERANCE_M = 0.3  # an emitter on a surface is in front of it by less than this
_WET_MATERIALS = (W.ASPHALT, W.PAVEMENT)


def scaled_intrinsics(k: np.ndarray, scale: float) -> np.ndarray:
    """K of an image resized by ``scale`` with pixel centres aligned (OpenCV resize convention)."""
    ks = np.array(k, dtype=np.float64).copy()
    ks[0, 0] *= scale
    ks[1, 1] *= scale
    ks[0, 2] = (k[0, 2] + 0.5) * scale - 0.5
    ks[1, 2] = (k[1, 2] + 0.5) * scale - 0.5
    return ks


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
    rgb: np.ndarray  # (H,W,3) float32 in [0,1] on the 8-bit grid, native size, as the camera records it
    depth: np.ndarray  # (H,W) float32 z-depth (m) at the frame time, 0 = no surface (sky)
    exposure_s: float = 0.0
    gain: float = 1.0
    aux: dict = field(default_factory=dict)  # diagnostics=True: per-pixel buffers (see _diagnostics)


def mirror_height(scene: W.Scene, origin: np.ndarray) -> float:
    """Height of the road below the camera: the plane wet-ground reflections mirror the scene in."""
    height = getattr(scene.road, "height", None)
    return float(height(float(origin[0]))) if height is not None else 0.0


def shade(
    lighting: L.Lighting,
    surf: Surface,
    scene: W.Scene,
    origin: np.ndarray,
    t_world_ego: np.ndarray | None,
    cfg: RenderConfig,
    shadows: bool = True,
    diag: dict | None = None,
) -> np.ndarray:
    """Radiance (N,3, cd/m^2) leaving the surface points: diffuse reflection of every light plus emission."""
    albedo = surf.albedo
    if lighting.wet:
        albedo = np.where(np.isin(surf.material, (*_WET_MATERIALS, W.KERB))[:, None], albedo * WET_DARKENING, albedo)
    lux = L.ambient_lux(lighting, surf.normal)
    if lighting.sun:
        sun = L.sun_lux(scene, surf.point, surf.normal, shadows)
        if diag is not None:
            diag["sun_lux"] = sun @ np.array([0.2126, 0.7152, 0.0722], np.float32)
            diag["sun_facing"] = surf.normal @ L.SUN_DIRECTION.astype(np.float32) > 0
        lux = lux + sun
    if lighting.street_lamps:
        lux = lux + L.lamp_lux(
            scene, surf.point, surf.normal, origin, cfg.lamp_reach_m, cfg.shadowed_lamps if shadows else 0
        )
    if lighting.vehicle_lights:
        lux = lux + L.headlight_lux(scene, surf.point, surf.normal, origin, cfg.lamp_reach_m, t_world_ego)
    return (albedo * lux / np.float32(np.pi) + L.surface_emission(lighting, surf)).astype(np.float32)


def _air(lighting: L.Lighting) -> np.ndarray:
    """Radiance of a long path of air (haze), the sky at the horizon."""
    return L.sky_radiance(lighting.sky, np.array([[1.0, 0.0, 0.02]]))[0] * np.float32(0.9)


def _add_emitters(img, scene, lighting, k, t_world_cam, visible, viewpoint, cfg, mirror_z=None) -> None:
    """Draw the point emitters seen from ``viewpoint`` into ``img`` where ``visible(ix, iy, z, dist)``."""
    emitters = L.point_emitters(scene, lighting, viewpoint, cfg.lamp_reach_m)
    if len(emitters) == 0:
        return
    h, w = img.shape[:2]
    _, u, v, z, dist, r_px, radiance = project_emitters(emitters, k, t_world_cam, w, h, mirror_z)
    ix, iy = np.clip(np.rint(u).astype(int), 0, w - 1), np.clip(np.rint(v).astype(int), 0, h - 1)
    keep = visible(ix, iy, z, dist)
    radiance = radiance * np.exp(-dist / lighting.haze_distance_m)[:, None].astype(np.float32)
    draw_emitters(img, u[keep], v[keep], r_px[keep], radiance[keep])


def _wet_ground(scene, ks, t_world_cam, size, dirs, hits, mask, surf, radiance, lighting, t_world_ego, cfg, z0):
    """Wet ground: Fresnel-weighted glossy (and in puddles sharp) reflection of the mirrored scene.
    Returns the new radiance and the reflection's share of it at each wet point."""
    ws, hs = size
    origin = t_world_cam[:3, 3]
    wet_pts = np.isin(surf.material, _WET_MATERIALS) & (hits.kind[mask] == GROUND)
    share = np.zeros(len(radiance), np.float32)
    if not wet_pts.any():
        return radiance, share
    wet = np.zeros(hits.kind.shape, bool)
    wet[mask] = wet_pts
    t_road = np.where(wet, hits.t, np.inf).astype(np.float32)
    rdirs, rhits = trace_camera(
        scene, ks, t_world_cam, ws, hs, MAX_VIEW_DISTANCE_M, include_ground=False, t_min=t_road, mirrored=True,
        mirror_z=z0,
    )
    refl = np.zeros((hs, ws, 3), np.float32)
    rmask = wet & (rhits.kind != SKY)
    air = _air(lighting)
    if rmask.any():
        pts = origin.astype(np.float32) + rhits.t[rmask][:, None] * rdirs[rmask]
        rsurf = surfaces(scene, pts, rhits, rmask, mirrored=True, mirror_z=z0)
        rad = shade(lighting, rsurf, scene, origin, t_world_ego, cfg, shadows=False)
        refl[rmask] = haze(rad, rhits.t[rmask] - hits.t[rmask], lighting.haze_distance_m, air)
    smask = wet & (rhits.kind == SKY)
    if smask.any():
        d = rdirs[smask].copy()
        d[:, 2] *= -1
        refl[smask] = L.sky_radiance(lighting.sky, d)
    mirrored_view = origin * np.array([1.0, 1.0, -1.0]) + np.array([0.0, 0.0, 2 * z0])

    def visible(ix, iy, z, dist):
        return wet[iy, ix] & (rhits.t[iy, ix] >= dist - EMITTER_DEPTH_TOLERANCE_M)

    _add_emitters(refl, scene, lighting, ks, t_world_cam, visible, mirrored_view, cfg, mirror_z=z0)
    f = ks[0, 0]
    sharp = cv2.GaussianBlur(refl, (0, 0), max(0.3, 2 * PUDDLE_ROUGHNESS_RAD * f))
    glossy = glossy_blur(refl, wet, 2 * WET_ROUGHNESS_RAD * f, cfg.glossy_downsample)
    n = surf.normal[wet_pts]
    cos_theta = -(dirs[wet] * n).sum(1)
    material = surf.material[wet_pts]
    puddle = np.where(material == W.ASPHALT, puddles(surf.point[wet_pts]), 0.0).astype(np.float32)
    out = radiance.copy()
    out[wet_pts], share[wet_pts] = combine_wet(radiance[wet_pts], sharp[wet], glossy[wet], cos_theta, material, puddle)
    return out, share


def _scene_radiance(scene, ks, t_world_cam, size, lighting, t_world_ego, cfg, diag):
    """(HDR image (hs,ws,3), z-depth (hs,ws)) at render resolution, emitters included."""
    ws, hs = size
    dirs, hits = trace_camera(scene, ks, t_world_cam, ws, hs, MAX_VIEW_DISTANCE_M)
    origin = t_world_cam[:3, 3]
    mask = hits.kind != SKY
    t = hits.t
    points = origin.astype(np.float32) + t[mask][:, None] * dirs[mask]
    surf = surfaces(scene, points, hits, mask)
    colour = shade(lighting, surf, scene, origin, t_world_ego, cfg, diag=diag)
    if lighting.wet:
        z0 = mirror_height(scene, origin)
        colour, share = _wet_ground(scene, ks, t_world_cam, size, dirs, hits, mask, surf, colour, lighting,
                                    t_world_ego, cfg, z0)
        diag["reflection_share"] = share
    colour = haze(colour, t[mask], lighting.haze_distance_m, _air(lighting))
    img = np.empty((hs, ws, 3), np.float32)
    img[mask] = colour
    img[~mask] = L.sky_radiance(lighting.sky, dirs[~mask])
    forward = t_world_cam[:3, 2].astype(np.float32)
    depth = np.where(mask, t * (dirs @ forward), 0.0).astype(np.float32)

    def visible(ix, iy, z, dist):
        d = depth[iy, ix]
        return (d <= 0) | (d >= z - EMITTER_DEPTH_TOLERANCE_M)

    _add_emitters(img, scene, lighting, ks, t_world_cam, visible, origin, cfg)
    diag["mask"], diag["material"], diag["kind"] = mask, surf.material, hits.kind[mask]
    return img, depth


def _velocity(pose_at) -> np.ndarray:
    """World velocity (m/s) of the camera at the frame time (central difference of ``pose_at``)."""
    if pose_at is None:
        return np.zeros(3)
    dt = 0.01
    return (pose_at(dt)[:3, 3] - pose_at(-dt)[:3, 3]) / (2 * dt)


def _optics(img, depth, ks, t_world_cam, scene, lighting, exposure, cfg, rng, pose_at, t_world_ego, lens_seed, time_s):
    """Spray, motion blur, falling drops, drops on the lens and glare, on the HDR image."""
    origin = t_world_cam[:3, 3]
    ego = L.ego_headlights(t_world_ego) if (t_world_ego is not None and lighting.vehicle_lights) else []
    if lighting.rain:
        def illuminance(pts):
            """Light on a droplet cloud: the ambient from all around, the ego beams facing them."""
            up = np.tile(np.array([[0.0, 0.0, 1.0]], np.float32), (len(pts), 1))
            lux = 0.5 * (L.ambient_lux(lighting, up) + L.ambient_lux(lighting, -up))
            for pos, fwd in ego:
                towards = (pos - pts) / np.linalg.norm(pos - pts, axis=1, keepdims=True)
                lux = lux + L.beam_lux(pts, towards.astype(np.float32), pos, fwd)
            return lux

        own = 2 * L.TAIL_LIGHT_CD / 2.0**2 * L.TAIL_COLOUR
        img = spray(img, depth, ks, t_world_cam, L.vehicle_lights(scene, origin, cfg.lamp_reach_m), illuminance,
                    own, time_s)
    img = motion_blur(img, depth, ks, t_world_cam, pose_at, exposure.time_s, cfg.motion_blur_taps)
    if lighting.rain:
        img = rain_streaks(img, ks, t_world_cam, _velocity(pose_at), exposure.time_s, ego, L.beam_lux,
                           rng)
        img = apply_drops(img, lens_drops(lens_seed, time_s))
    return glare(img, cfg.glare_downsample)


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
    config: RenderConfig | None = None,
    frame_hz: float | None = None,
    diagnostics: bool = False,
) -> Render:
    """Render one camera view.  ``t_world_cam`` maps camera points (x right, y down, z forward) to
    the world; ``k`` is the native-resolution pinhole matrix of the undistorted image.

    ``pose_at(dt)`` gives ``T_world_cam`` ``dt`` seconds after the frame's time (for motion blur over
    the exposure; None: a static camera); ``lens_seed`` and ``time_s`` (seconds on the drive's own clock)
    make lens state such as rain drops persist across the frames of one drive (None: ``frame_seed``).
    ``config`` holds the quality knobs, ``frame_hz`` the camera's frame rate (it caps the exposure time).
    ``effects=False`` renders what an ideal camera would record: static, noise-free, without lens effects, at
    a fixed exposure set by incident-light metering of the condition (no auto-exposure changes between
    frames)."""
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {CONDITIONS}")
    cfg = config or RenderConfig()
    lighting = L.LIGHTING[condition]
    ws, hs = max(1, round(width * render_scale)), max(1, round(height * render_scale))
    ks = scaled_intrinsics(k, ws / width)
    diag: dict = {}
    img, depth = _scene_radiance(scene, ks, t_world_cam, (ws, hs), lighting, t_world_ego, cfg, diag)
    exposure = meter(img, frame_hz) if effects else incident_exposure(lighting.incident_lx, frame_hz)
    rng = np.random.default_rng(frame_seed)
    if effects:
        img = _optics(img, depth, ks, t_world_cam, scene, lighting, exposure, cfg, rng, pose_at, t_world_ego,
                      frame_seed if lens_seed is None else lens_seed, time_s)
    native_depth = _upsample_depth(depth, width, height)
    if (ws, hs) != (width, height):
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)
    dn = capture(img, exposure, rng if effects else None)
    out = Render(display(dn), native_depth, exposure.time_s, exposure.gain)
    if diagnostics:
        out.aux = _diagnostics(diag, img, dn, exposure, (ws, hs))
    return out


def _diagnostics(diag: dict, img: np.ndarray, dn: np.ndarray, exposure, size) -> dict:
    """Per-pixel buffers for the realism figures.  At render resolution: ``road`` (asphalt ground), ``sun_lux``
    (direct sun illuminance, 0 in shadow; day-clear), ``sun_facing`` (the surface faces the sun:
    n . s > 0; day-clear), ``reflection_share`` (the reflection's share of a wet
    ground pixel's luminance; wet conditions).  At native resolution: ``snr`` (expected signal over noise of
    the pixel's luminance, in electrons: :func:`sensor.snr`), ``saturated`` (any channel at full well or the
    ADC maximum)."""
    ws, hs = size
    mask = diag["mask"]

    def as_map(values):
        m = np.zeros((hs, ws), np.float32)
        m[mask] = values
        return m

    ground = (diag["kind"] == GROUND) & np.isin(diag["material"], _WET_MATERIALS)
    channel_max = np.maximum(np.maximum(img[..., 0], img[..., 1]), img[..., 2])
    dn_max = np.maximum(np.maximum(dn[..., 0], dn[..., 1]), dn[..., 2])
    aux = {
        "road": as_map(ground & (diag["material"] == W.ASPHALT)) > 0,
        "snr": snr(img, exposure),
        "saturated": (dn_max >= ADC_MAX) | (electrons(channel_max, exposure) >= FULL_WELL_E),
    }
    if "sun_lux" in diag:
        aux["sun_lux"] = as_map(diag["sun_lux"])
        aux["sun_facing"] = as_map(diag["sun_facing"]) > 0
    if "reflection_share" in diag:
        aux["reflection_share"] = as_map(diag["reflection_share"])
    return aux
