"""Shadow rays: is the segment between a surface point and a light blocked by a box or a tree crown?

All shadow rays of one light share a geometry that makes culling cheap; each occluder is tested only
against the points it can possibly shadow:

* **Sun** (parallel rays): points and occluders are projected orthographically along the sun direction onto
  the plane perpendicular to it.  A box can shadow only the points inside the rectangle bounding its eight
  projected corners (the projection of a convex box is the hull of its projected corners), and only points
  farther from the sun than the box's nearest corner.
* **Point light** (rays from one origin, the light): around the light each point has an azimuth and an
  elevation slope ``dz / horizontal distance``.  A box can shadow only points inside the azimuth window its
  footprint subtends (the extreme azimuths of a convex footprint are at its corners; the whole circle when
  the footprint contains the light) and inside a conservative slope window (from the box's height range and
  its nearest / farthest horizontal distance), and only points farther away than the box's nearest point.

Candidates are found by sorting the points along the first coordinate (one binary search per occluder)
and masking the second; the exact slab test (boxes) or quadratic (spheres) then decides.  The ground never
occludes.  Tree crowns are spheres that let :data:`FOLIAGE_TRANSMITTANCE` of the light through (gaps
between leaves).
"""

from __future__ import annotations

import numpy as np

FOLIAGE_TRANSMITTANCE = 0.2
SHADOW_BIAS_M = 0.01  # rays start this far off the surface along its normal (no self-shadowing)
_EPS = 1e-4
_UNIT_CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)


def _box_corners(boxes, index: np.ndarray) -> np.ndarray:
    local = _UNIT_CUBE[None] * boxes.half[index][:, None, :]
    c, s = np.cos(boxes.yaw[index])[:, None], np.sin(boxes.yaw[index])[:, None]
    wx = c * local[..., 0] - s * local[..., 1]
    wy = s * local[..., 0] + c * local[..., 1]
    return np.stack([wx, wy, local[..., 2]], -1) + boxes.centre[index][:, None, :]


class _Rays:
    """Shadow rays ``o + t d`` (components as float32 arrays), hit only for ``_EPS < t < t_max``."""

    def __init__(self, origin, direction, t_max):
        self.o = [np.array(origin[..., i], np.float32) for i in range(3)]  # copies: contiguous components
        self.d = [np.array(direction[..., i], np.float32) for i in range(3)]
        self.t_max = np.asarray(t_max, np.float32)

    def _take(self, parts, idx):
        return [p if p.ndim == 0 else p[idx] for p in parts]

    def hit_box(self, idx, centre, yaw, half) -> np.ndarray:
        """Slab test of the rays ``idx`` against one yaw-oriented box."""
        ox, oy, oz = self._take(self.o, idx)
        dx, dy, dz = self._take(self.d, idx)
        c, s = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
        rx, ry, rz = ox - np.float32(centre[0]), oy - np.float32(centre[1]), oz - np.float32(centre[2])
        o_loc = (c * rx + s * ry, -s * rx + c * ry, rz)
        d_loc = (c * dx + s * dy, -s * dx + c * dy, dz)
        near = far = None
        with np.errstate(divide="ignore", invalid="ignore"):
            for o, d, h in zip(o_loc, d_loc, half):
                inv = np.float32(1.0) / d
                t1, t2 = (np.float32(-h) - o) * inv, (np.float32(h) - o) * inv
                lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
                near = lo if near is None else np.maximum(near, lo)
                far = hi if far is None else np.minimum(far, hi)
        t_max = self.t_max if self.t_max.ndim == 0 else self.t_max[idx]
        return (far >= near) & (near > _EPS) & (near < t_max)

    def hit_sphere(self, idx, centre, radius) -> np.ndarray:
        ox, oy, oz = self._take(self.o, idx)
        dx, dy, dz = self._take(self.d, idx)
        rx, ry, rz = ox - np.float32(centre[0]), oy - np.float32(centre[1]), oz - np.float32(centre[2])
        b = dx * rx + dy * ry + dz * rz
        disc = b * b - (rx * rx + ry * ry + rz * rz - np.float32(radius * radius))
        root = np.sqrt(np.maximum(disc, 0))
        t0, t1 = -b - root, -b + root
        t_max = self.t_max if self.t_max.ndim == 0 else self.t_max[idx]
        return (disc >= 0) & (t1 > _EPS) & (t0 < t_max)


def _occlude(rays: _Rays, a, b, reach, boxes, box_rows, spheres, sphere_rows, n: int) -> np.ndarray:
    """Transmittance (n,) along the rays.  ``*_rows``: (index, a0, a1, b0, b1, near) windows per occluder,
    biggest occluders first (they settle most points, which later ones then skip)."""
    order = np.argsort(a, kind="stable")
    a_sorted = a[order]
    vis = np.ones(n, np.float32)
    alive = np.ones(n, bool)
    for rows, is_box in ((box_rows, True), (sphere_rows, False)):
        if len(rows[0]) == 0:
            continue
        index, a0, a1, b0, b1, near = rows
        i0 = np.searchsorted(a_sorted, a0, side="left")
        i1 = np.searchsorted(a_sorted, a1, side="right")
        for r in np.flatnonzero(i1 > i0):
            idx = order[i0[r] : i1[r]]
            bi = b[idx]
            idx = idx[(bi >= b0[r]) & (bi <= b1[r]) & (reach[idx] > near[r]) & alive[idx]]
            if len(idx) == 0:
                continue
            j = int(index[r])
            if is_box:
                hit = idx[rays.hit_box(idx, boxes.centre[j], boxes.yaw[j], boxes.half[j])]
                vis[hit] = 0.0
                alive[hit] = False
            else:
                hit = idx[rays.hit_sphere(idx, spheres.centre[j], spheres.radius[j])]
                vis[hit] *= np.float32(FOLIAGE_TRANSMITTANCE)
    return vis


def _sun_basis(sun: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([0.0, 0.0, 1.0]) if abs(sun[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(sun, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(sun, e1)


def sun_visibility(scene, points: np.ndarray, normals: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Fraction (N,) of the sun each point sees (0 in a box's shadow); points facing away get 0."""
    sun = np.asarray(sun, np.float64) / np.linalg.norm(sun)
    vis = np.zeros(len(points), np.float32)
    facing = normals @ sun.astype(np.float32) > 0
    if not facing.any():
        return vis
    p = points[facing].astype(np.float64) + SHADOW_BIAS_M * normals[facing]
    e1, e2 = _sun_basis(sun)
    a, b, reach = p @ e1, p @ e2, -(p @ sun)
    box_rows, sphere_rows = (np.zeros(0),) * 6, (np.zeros(0),) * 6
    boxes = scene.boxes
    if len(boxes):
        corners = _box_corners(boxes, np.arange(len(boxes)))
        ca, cb, cr = corners @ e1, corners @ e2, -(corners @ sun)
        a0, a1, b0, b1, near = ca.min(1), ca.max(1), cb.min(1), cb.max(1), cr.min(1)
        overlap = (a1 >= a.min()) & (a0 <= a.max()) & (b1 >= b.min()) & (b0 <= b.max())
        keep = np.flatnonzero(overlap & (near < reach.max()))
        keep = keep[np.argsort(-((a1 - a0) * (b1 - b0))[keep], kind="stable")]
        box_rows = (keep, a0[keep], a1[keep], b0[keep], b1[keep], near[keep])
    spheres = scene.spheres
    if len(spheres):
        sa, sb, sr, r = spheres.centre @ e1, spheres.centre @ e2, -(spheres.centre @ sun), spheres.radius
        k = np.flatnonzero((sa + r >= a.min()) & (sa - r <= a.max()) & (sr - r < reach.max()))
        sphere_rows = (k, sa[k] - r[k], sa[k] + r[k], sb[k] - r[k], sb[k] + r[k], sr[k] - r[k])
    rays = _Rays(p, np.asarray(sun, np.float32), np.float32(np.inf))
    vis[facing] = _occlude(rays, a, b, reach, boxes, box_rows, spheres, sphere_rows, len(p))
    return vis


def _slope_window(dz0, dz1, r_min, r_max):
    """Conservative range of dz / r over dz in [dz0, dz1], r in [r_min, r_max] (r_min may be 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        hi = np.where(dz1 > 0, dz1 / r_min, dz1 / r_max)
        lo = np.where(dz0 < 0, dz0 / r_min, dz0 / r_max)
    return np.where(np.isnan(lo), -np.inf, lo), np.where(np.isnan(hi), np.inf, hi)


def _azimuth_rows(index, lo, hi, b0, b1, near, full):
    """Windows with azimuths inside [-pi, pi]: a window past +-pi is split in two, ``full`` ones cover all."""
    lo, hi = np.where(full, -np.pi, lo), np.where(full, np.pi, hi)
    parts = [(index, np.maximum(lo, -np.pi), np.minimum(hi, np.pi), b0, b1, near)]
    under, over = ~full & (lo < -np.pi), ~full & (hi > np.pi)
    parts.append((index[under], lo[under] + 2 * np.pi, np.full(under.sum(), np.pi), b0[under], b1[under], near[under]))
    parts.append((index[over], np.full(over.sum(), -np.pi), hi[over] - 2 * np.pi, b0[over], b1[over], near[over]))
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(6))


def _box_light_rows(boxes, light: np.ndarray, reach: float):
    """(index, a0, a1, b0, b1, near) windows of the boxes that may shadow points within ``reach``."""
    near = np.linalg.norm(boxes.centre - light, axis=1) - np.linalg.norm(boxes.half, axis=1)
    idx = np.flatnonzero(near < reach)
    near = np.maximum(near[idx], 0.0)
    rel = _box_corners(boxes, idx) - light  # (m,8,3)
    c, s = np.cos(boxes.yaw[idx]), np.sin(boxes.yaw[idx])
    d = light[:2] - boxes.centre[idx, :2]
    lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    hx, hy = boxes.half[idx, 0], boxes.half[idx, 1]
    r_min = np.hypot(np.maximum(np.abs(lx) - hx, 0.0), np.maximum(np.abs(ly) - hy, 0.0))
    r_max = np.hypot(rel[..., 0], rel[..., 1]).max(1)
    b0, b1 = _slope_window(rel[..., 2].min(1), rel[..., 2].max(1), r_min, r_max)
    phi_c = np.arctan2(-d[:, 1], -d[:, 0])  # azimuth of the box centre seen from the light
    dphi = np.arctan2(rel[..., 1], rel[..., 0]) - phi_c[:, None]
    dphi = np.arctan2(np.sin(dphi), np.cos(dphi))
    order = np.argsort(-np.prod(boxes.half[idx], axis=1) / np.maximum(near, 0.5) ** 2, kind="stable")  # ~ size
    rows = (idx, phi_c + dphi.min(1), phi_c + dphi.max(1), b0, b1, near, r_min <= 1e-9)
    return _azimuth_rows(*(r[order] for r in rows))


def _sphere_light_rows(spheres, light: np.ndarray, reach: float):
    rel = spheres.centre - light
    dist = np.linalg.norm(rel, axis=1)
    k = np.flatnonzero(dist - spheres.radius < reach)
    rel, r, dist = rel[k], spheres.radius[k], dist[k]
    d_xy = np.hypot(rel[:, 0], rel[:, 1])
    b0, b1 = _slope_window(rel[:, 2] - r, rel[:, 2] + r, np.maximum(d_xy - r, 0.0), d_xy + r)
    phi_c = np.arctan2(rel[:, 1], rel[:, 0])
    half = np.arcsin(np.clip(r / np.maximum(d_xy, 1e-9), 0.0, 1.0))
    return _azimuth_rows(k, phi_c - half, phi_c + half, b0, b1, np.maximum(dist - r, 0.0), d_xy <= r)


def point_light_visibility(scene, points: np.ndarray, normals: np.ndarray, light: np.ndarray) -> np.ndarray:
    """Fraction (N,) of a point light each point sees; points facing away get 0."""
    light = np.asarray(light, np.float64)
    vis = np.zeros(len(points), np.float32)
    lf = light.astype(np.float32)
    facing = (
        normals[:, 0] * (lf[0] - points[:, 0]) + normals[:, 1] * (lf[1] - points[:, 1])
        + normals[:, 2] * (lf[2] - points[:, 2])
    ) > 0
    if not facing.any():
        return vis
    p = points[facing] + np.float32(SHADOW_BIAS_M) * normals[facing]
    rx, ry, rz = p[:, 0] - lf[0], p[:, 1] - lf[1], p[:, 2] - lf[2]
    r_xy = np.sqrt(rx * rx + ry * ry)
    dist = np.sqrt(r_xy * r_xy + rz * rz)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(r_xy > 0, rz / r_xy, np.copysign(np.float32(np.inf), rz))
    reach = float(dist.max())
    box_rows = _box_light_rows(scene.boxes, light, reach) if len(scene.boxes) else (np.zeros(0),) * 6
    sphere_rows = _sphere_light_rows(scene.spheres, light, reach) if len(scene.spheres) else (np.zeros(0),) * 6
    # Rays from the light towards the points (the same segments): one origin for all of them.
    unit = np.stack([rx, ry, rz], -1) / np.maximum(dist, 1e-6)[:, None]
    rays = _Rays(lf, unit, dist - np.float32(1e-3))
    azimuth = np.arctan2(ry, rx)
    vis[facing] = _occlude(rays, azimuth, slope, dist, scene.boxes, box_rows, scene.spheres, sphere_rows, len(p))
    return vis
