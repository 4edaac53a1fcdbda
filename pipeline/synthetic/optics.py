"""The lens between the scene and the sensor: small bright emitters, glare, ghosts and water drops.

All of it acts on the linear HDR radiance image (cd/m^2), before the sensor:

* **Emitter discs**: a source of luminous intensity ``I`` (cd) and radius ``r`` at distance ``d`` is a disc
  of radius ``f r / d`` pixels and radiance ``I / (pi r^2)``; discs smaller than a pixel deposit the same
  energy (``radiance x disc area``) bilinearly, so a far lamp neither vanishes nor flickers.
* **Glare** (veiling glare and bloom): the lens' point-spread function is a core plus a long tail from
  scattering in the glass and on its surfaces, modelled as :data:`GLARE_TAIL` Gaussians (fraction of the
  energy, width as a fraction of the image width).  Around a lamp that is 10^3-10^4 times brighter than the
  street the tail is a visible halo that saturates near the source; by day it only lowers contrast a little.
* **Ghosts** (lens flare): inter-reflections between lens surfaces form defocused, point-mirrored copies of
  the image (magnification ``m`` about the optical centre, ``m < 0`` inverted) carrying ~1e-4 of its energy
  each, tinted by the anti-reflection coatings.  Only very bright sources make them visible.
* **Drops on the lens** (rain): a drop is a strong lens right on the front glass, far out of focus: inside
  its soft-edged footprint the image is an inverted, shrunken, blurred view of a wider region around it,
  slightly darkened towards the rim (light lost to internal reflection).  Drops
  persist: they are born at random times (:data:`DROP_BIRTH_RATE_HZ`), live 2-10 s, and a few slide slowly
  down; their state is a function of the lens seed and the drive clock, not of the frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.utils.hashing import stable_seed

# (energy fraction, sigma as a fraction of the image width) of the glare tail.
GLARE_CORE_TAIL = (0.02, 0.003)  # narrow halo, computed at render resolution
GLARE_TAIL = ((0.012, 0.015), (0.005, 0.06))  # wide halos, computed at reduced resolution
# (magnification about the centre, energy fraction, defocus sigma / width, tint) of the ghost images.
GHOSTS = (
    (-0.6, 1.2e-4, 0.010, (0.55, 0.75, 1.0)),
    (-1.3, 0.8e-4, 0.022, (1.0, 0.65, 0.35)),
    (0.45, 0.6e-4, 0.016, (0.6, 1.0, 0.65)),
)
DROP_BIRTH_RATE_HZ = 1.5
DROP_LIFE_S = (2.0, 10.0)
DROP_RADIUS = (0.006, 0.028)  # fraction of the image width
DROP_SLIDING_FRACTION = 0.3  # of drops slide, at up to DROP_SLIDE_SPEED image heights per second
DROP_SLIDE_SPEED = 0.03
DROP_FADE_S = 0.25  # drops grow in / dry out over this time
DROP_FIELD = 2.5  # a drop shows an inverted view of a region this many times its radius
DROP_BLUR = 0.3  # defocus of the view through a drop (sigma / radius): the drop sits on the front glass
DROP_EDGE = (0.6, 1.3)  # its footprint fades out between these radii (the out-of-focus edge)
DROP_RIM_DARKENING = 0.2
_DROP_BIN_S = 1.0


def draw_emitters(img: np.ndarray, u, v, radius_px, radiance) -> None:
    """Add emitter discs in place: centres ``(u, v)`` (pixel coordinates, centres at integers), ``radius_px``,
    disc radiance (M,3)."""
    h, w = img.shape[:2]
    for ui, vi, ri, li in zip(u, v, radius_px, radiance):
        if ri >= 0.75:
            layer_box = int(np.ceil(ri)) + 2
            x0, x1 = max(0, int(ui) - layer_box), min(w, int(ui) + layer_box + 1)
            y0, y1 = max(0, int(vi) - layer_box), min(h, int(vi) + layer_box + 1)
            if x1 <= x0 or y1 <= y0:
                continue
            yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
            cover = np.clip(ri + 0.5 - np.hypot(xx - ui, yy - vi), 0.0, 1.0)  # anti-aliased disc
            img[y0:y1, x0:x1] += cover[..., None] * li
        else:
            energy = li * np.float32(np.pi * ri * ri)
            ix, iy = int(np.floor(ui)), int(np.floor(vi))
            ax, ay = ui - ix, vi - iy
            corners = ((0, 0, (1 - ax) * (1 - ay)), (1, 0, ax * (1 - ay)), (0, 1, (1 - ax) * ay), (1, 1, ax * ay))
            for dx, dy, wgt in corners:
                x, y = ix + dx, iy + dy
                if 0 <= x < w and 0 <= y < h:
                    img[y, x] += np.float32(wgt) * energy


def project_emitters(emitters, k: np.ndarray, t_world_cam: np.ndarray, width: int, height: int, mirror_z=None):
    """Pixel positions ``(index, u, v, z, distance, radius_px, radiance)`` of the emitters in view (u, v in
    pixel coordinates, pixel centres at integers).  ``mirror_z``: project their mirror images in the
    plane ``z = mirror_z`` instead (reflections in a wet road)."""
    pos = np.asarray(emitters.position, np.float64).copy()
    if mirror_z is not None:
        pos[:, 2] = 2 * mirror_z - pos[:, 2]
    t_cam_world = np.linalg.inv(t_world_cam)
    pc = pos @ t_cam_world[:3, :3].T + t_cam_world[:3, 3]
    z = pc[:, 2]
    front = z > 0.3
    zs = np.where(front, z, 1.0)
    u = k[0, 0] * pc[:, 0] / zs + k[0, 2]
    v = k[1, 1] * pc[:, 1] / zs + k[1, 2]
    r_px = k[0, 0] * emitters.radius / zs
    inside = front & (u > -r_px) & (u < width + r_px) & (v > -r_px) & (v < height + r_px)
    idx = np.flatnonzero(inside)
    dist = np.linalg.norm(pc[idx], axis=1)
    area = np.pi * emitters.radius[idx] ** 2
    radiance = emitters.intensity[idx] / area[:, None].astype(np.float32)
    return idx, u[idx], v[idx], z[idx], dist, r_px[idx], radiance


def glare(img: np.ndarray, downsample: int) -> np.ndarray:
    """The image seen through the lens' point-spread function (core, halos) plus its ghost images."""
    h, w = img.shape[:2]
    frac, sigma = GLARE_CORE_TAIL
    tails = sum(f for f, _ in GLARE_TAIL) + frac
    out = (1.0 - tails - sum(g[1] for g in GHOSTS)) * img + frac * cv2.GaussianBlur(img, (0, 0), max(0.3, sigma * w))
    ws, hs = max(8, w // downsample), max(8, h // downsample)
    small = cv2.resize(img, (ws, hs), interpolation=cv2.INTER_AREA)
    wide = np.zeros_like(small)
    for frac, sigma in GLARE_TAIL:
        wide += frac * cv2.GaussianBlur(small, (0, 0), sigma * ws)
    cx, cy = (ws - 1) / 2.0, (hs - 1) / 2.0
    for m, energy, sigma, tint in GHOSTS:
        warp = np.array([[m, 0.0, (1 - m) * cx], [0.0, m, (1 - m) * cy]], np.float32)
        ghost = cv2.warpAffine(small, warp, (ws, hs), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        ghost = cv2.GaussianBlur(ghost, (0, 0), sigma * ws) * np.asarray(tint, np.float32)
        wide += (energy / (m * m)) * ghost  # magnifying spreads the energy over m^2 the area
    return out + cv2.resize(wide, (w, h), interpolation=cv2.INTER_LINEAR)


@dataclass(frozen=True)
class Drop:
    """A drop on the lens at one instant: centre (x, y) in image widths / heights, radius in widths,
    opacity in [0, 1] (fading in and out)."""

    x: float
    y: float
    radius: float
    opacity: float


def lens_drops(lens_seed: int, time_s: float) -> list[Drop]:
    """The drops on the lens at ``time_s`` on the drive's clock: births of a Poisson process in time, each
    drop with its own lifetime, size and slide, all drawn from (lens_seed, birth second)."""
    out = []
    first_bin = int(np.floor((time_s - DROP_LIFE_S[1]) / _DROP_BIN_S))
    for b in range(first_bin, int(np.floor(time_s / _DROP_BIN_S)) + 1):
        rng = np.random.default_rng(stable_seed(lens_seed, "lens-drops", b))
        for _ in range(int(rng.poisson(DROP_BIRTH_RATE_HZ * _DROP_BIN_S))):
            born = (b + rng.uniform()) * _DROP_BIN_S
            life = rng.uniform(*DROP_LIFE_S)
            x, y, radius = rng.uniform(), rng.uniform(), rng.uniform(*DROP_RADIUS)
            slide = rng.uniform(0, DROP_SLIDE_SPEED) if rng.uniform() < DROP_SLIDING_FRACTION else 0.0
            age = time_s - born
            if 0.0 <= age <= life:
                fade = min(1.0, age / DROP_FADE_S, (life - age) / DROP_FADE_S)
                out.append(Drop(x, y + slide * age, radius, fade))
    return out


def apply_drops(img: np.ndarray, drops: list[Drop]) -> np.ndarray:
    """The image through the drops on the lens."""
    h, w = img.shape[:2]
    out = img.copy()
    for d in drops:
        r, cx, cy = d.radius * w, d.x * w, d.y * h
        pad = int(np.ceil(DROP_EDGE[1] * r)) + 2
        x0, x1 = max(0, int(cx) - pad), min(w, int(cx) + pad + 1)
        y0, y1 = max(0, int(cy) - pad), min(h, int(cy) + pad + 1)
        if x1 <= x0 or y1 <= y0 or r < 0.5:
            continue
        yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        dx, dy = xx - cx, yy - cy
        rr = np.sqrt(dx * dx + dy * dy) / r
        # A ball-like lens: an inverted view of a field DROP_FIELD times its size, far out of focus.
        map_x = np.clip(cx - DROP_FIELD * dx, 0, w - 1).astype(np.float32)
        map_y = np.clip(cy - DROP_FIELD * dy, 0, h - 1).astype(np.float32)
        inside = cv2.GaussianBlur(cv2.remap(img, map_x, map_y, cv2.INTER_LINEAR), (0, 0), max(0.5, DROP_BLUR * r))
        edge = np.clip((DROP_EDGE[1] - rr) / (DROP_EDGE[1] - DROP_EDGE[0]), 0.0, 1.0)
        alpha = (d.opacity * edge * edge * (3 - 2 * edge))[..., None]
        rim = 1.0 - DROP_RIM_DARKENING * np.exp(-((rr - 0.9) ** 2) / 0.05)[..., None]  # internal reflection
        out[y0:y1, x0:x1] = out[y0:y1, x0:x1] * (1 - alpha) + alpha * inside * rim
    return out
