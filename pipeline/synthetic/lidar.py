"""Lidar returns from the synthetic world: ranges and reflectances of exact ray casts."""

from __future__ import annotations

import numpy as np

from pipeline.synthetic import world as W
from pipeline.synthetic.raytrace import BOX, SKY, box_hit, components, rays_near, trace_rays
from pipeline.synthetic.surfaces import surfaces

_LUMA = np.array([0.3, 0.59, 0.11], np.float32)


def cast_lidar_timed(world: W.World, origins: np.ndarray, dirs: np.ndarray, taus: np.ndarray, max_range: float):
    """Like :func:`cast_lidar` for rays taken at different scene times ``taus`` (N,) from per-ray
    ``origins`` (N,3) (a push-broom laser sweeping many scans): moving road users are placed at each
    ray's own time, so every return is exact."""
    static = world.static_scene()
    hits = trace_rays(static, origins, dirs, max_range)
    car_refl = np.zeros(len(dirs), np.float32)
    on_car = np.zeros(len(dirs), bool)
    centre = origins.mean(0)
    spread = float(np.linalg.norm(origins - centre, axis=1).max())
    o32, d32 = components(origins), components(dirs)
    for c, yaw, half, material, colour in world.moving_parts(taus, centre, max_range + spread):
        # the part's bounding sphere at each ray's own time: only those rays need the exact test
        idx = rays_near(components(c), float(np.linalg.norm(half)), o32, d32)
        if idx.size == 0:
            continue
        t, ok, _ = box_hit(c[idx], yaw[idx], half, origins[idx], dirs[idx])
        better = ok & (t < hits.t[idx]) & (t <= max_range)
        if better.any():
            sel = idx[better]
            hits.t[sel] = t[better]
            hits.kind[sel] = BOX
            on_car[sel] = True
            dark = material in (W.CAR_GLASS, W.TYRE)
            car_refl[sel] = 0.05 if dark else float(colour @ _LUMA)
    rng_ = hits.t.astype(np.float64)
    refl = car_refl.copy()
    mask = (hits.kind != SKY) & ~on_car
    if mask.any():
        pts = origins[mask].astype(np.float32) + hits.t[mask][:, None] * dirs[mask].astype(np.float32)
        surf = surfaces(static, pts, hits, mask)
        refl[mask] = np.where(surf.material == W.CAR_GLASS, 0.05, surf.albedo @ _LUMA)
    return rng_, refl


def cast_lidar(scene: W.Scene, origin: np.ndarray, dirs: np.ndarray, max_range: float):
    """Ranges (m, inf = no return) and reflectances in [0,1] of lidar beams from ``origin``."""
    hits = trace_rays(scene, origin, dirs, max_range)
    rng_ = hits.t.astype(np.float64)
    refl = np.zeros(len(rng_), np.float32)
    mask = hits.kind != SKY
    if mask.any():
        pts = np.asarray(origin, np.float32) + hits.t[mask][:, None] * np.asarray(dirs, np.float32)[mask]
        surf = surfaces(scene, pts, hits, mask)
        refl[mask] = np.where(surf.material == W.CAR_GLASS, 0.05, surf.albedo @ _LUMA)
    return rng_, refl
