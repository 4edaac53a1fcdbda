"""Exact ray casting against the analytic world (sloped ground with kerbs, yaw-oriented boxes, spheres).

Rays share one origin (a camera centre or a lidar), which makes per-object culling cheap: a camera
tests each object only inside its projected screen rectangle; a lidar tests only objects within range,
each only against the rays that pass its bounding sphere.
The result is a per-ray hit record (distance along the unit ray, what was hit, which face) from
which shading derives normals, surface coordinates and materials.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.synthetic.road import first_height_crossing
from pipeline.synthetic.world import ASPHALT, KERB, Scene

# Hit kinds.
SKY, GROUND, BOX, SPHERE = 0, 1, 2, 3
_EPS = 1e-4  # minimum hit distance (m), so a ray never hits the surface it starts on
GROUND_MAX_M = 400.0  # ground farther than this along a ray is not looked for
KERB_BISECTIONS = 14  # kerb-face crossing located to (layer length) / 2^14: < 1 mm


@dataclass
class Hits:
    """Per-ray hit record; all arrays share the ray array's leading shape."""

    t: np.ndarray  # distance along the unit ray (inf = nothing)
    kind: np.ndarray  # SKY, GROUND, BOX, SPHERE
    index: np.ndarray  # object index within its kind (ground: material id)
    face: np.ndarray  # box face 0..5 = -x,+x,-y,+y,-z,+z in the box frame


def _new_hits(shape) -> Hits:
    return Hits(
        np.full(shape, np.inf, np.float32),
        np.zeros(shape, np.int8),
        np.zeros(shape, np.int32),
        np.zeros(shape, np.int8),
    )


def intersect_ground(scene: Scene, origin: np.ndarray, dirs: np.ndarray, hits: Hits,
                     max_distance: float = GROUND_MAX_M) -> None:
    """The ground of :mod:`.road`, exactly: the carriageway at ``h(X)``, raised ground (pavements, verges,
    squares) at ``h(X) + kerb``, and the kerb faces between them.

    A ray from above the ground first meets the raised level at ``t_top`` and the carriageway level at
    ``t_low`` (closed-form quadratic roots, :func:`first_height_crossing`).  If the ground is raised where
    it meets the raised level, that is the hit; else, if it meets the carriageway level over carriageway,
    that is the hit; else it enters raised ground through a kerb face between the two, found by bisection
    on the ray (the face is vertical, so the crossing of the carriageway/raised boundary is the hit).
    ``origin`` is one point (3,) or one per ray (..., 3).
    """
    road = scene.road
    d = dirs.reshape(-1, 3).astype(np.float64)
    o = np.broadcast_to(np.asarray(origin, np.float64), dirs.shape).reshape(-1, 3)
    # f(t) = height above the ground along the ray has f' >= dz - G |dx|: positive means it never lands.
    steepest = float(np.abs(road.height_coef[:, 1]).max(initial=0.0))  # h' is extreme at piece ends (C1)
    cand = np.flatnonzero(d[:, 2] - steepest * np.abs(d[:, 0]) < 0)
    if cand.size == 0:
        return
    oc, dc = o[cand], d[cand]
    t_top, t_low = first_height_crossing(road, oc, dc, (road.kerb_height, 0.0), max_distance)
    t = np.full(len(cand), np.inf)
    material = np.zeros(len(cand), np.int32)
    top = np.isfinite(t_top)
    at = _points(oc, dc, np.where(top, t_top, 0.0))
    raised_top, mat_top = road.ground_at(at[:, 0], at[:, 1])
    pavement = top & raised_top
    t[pavement], material[pavement] = t_top[pavement], mat_top[pavement]
    low = top & ~raised_top & np.isfinite(t_low)
    at = _points(oc, dc, np.where(low, t_low, 0.0))
    raised_low, _ = road.ground_at(at[:, 0], at[:, 1])
    carriageway = low & ~raised_low
    t[carriageway], material[carriageway] = t_low[carriageway], ASPHALT
    face = np.flatnonzero(low & raised_low)
    if face.size:
        t[face], material[face] = _kerb_face(road, oc[face], dc[face], t_top[face], t_low[face]), KERB
    flat = np.full(d.shape[0], np.inf)
    flat[cand] = t
    mat = np.zeros(d.shape[0], np.int32)
    mat[cand] = material
    flat, mat = flat.reshape(dirs.shape[:-1]), mat.reshape(dirs.shape[:-1])
    better = (flat > _EPS) & (flat < hits.t)
    hits.t[better] = flat[better]
    hits.kind[better] = GROUND
    hits.index[better] = mat[better]


def _points(origin: np.ndarray, dirs: np.ndarray, t: np.ndarray) -> np.ndarray:
    return origin + t[:, None] * dirs


def _kerb_face(road, origin, dirs, t_lo, t_hi) -> np.ndarray:
    """First point of raised ground on the ray between ``t_lo`` (over carriageway) and ``t_hi`` (raised)."""
    lo, hi = t_lo.copy(), t_hi.copy()
    for _ in range(KERB_BISECTIONS):
        mid = 0.5 * (lo + hi)
        p = _points(origin, dirs, mid)
        raised, _ = road.ground_at(p[:, 0], p[:, 1])
        hi = np.where(raised, mid, hi)
        lo = np.where(raised, lo, mid)
    return hi


def _box_slab(o_local: np.ndarray, d_local: tuple, half: np.ndarray):
    """Slab test in the box frame; returns (t_near, hit mask, face)."""
    t_near = None
    t_far = None
    face = None
    for axis in range(3):
        d = d_local[axis]
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1 = (-half[axis] - o_local[axis]) * inv
        t2 = (half[axis] - o_local[axis]) * inv
        tn = np.minimum(t1, t2)
        tf = np.maximum(t1, t2)
        # Entering through the -axis face when travelling towards +axis.
        f = np.where(d > 0, 2 * axis, 2 * axis + 1).astype(np.int8)
        if t_near is None:
            t_near, t_far, face = tn, tf, f
        else:
            take = tn > t_near
            t_near = np.where(take, tn, t_near)
            face = np.where(take, f, face)
            t_far = np.minimum(t_far, tf)
    return t_near, (t_far >= t_near) & (t_near > _EPS), face


def box_hit(centre, yaw, half, origin: np.ndarray, dirs: np.ndarray):
    """(t, hit, face) of rays against one yaw-oriented box; ``centre``/``yaw`` may be per ray."""
    c, s = np.cos(yaw), np.sin(yaw)
    rel = origin - centre
    o_local = (c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2])
    dx, dy = dirs[..., 0], dirs[..., 1]
    d_local = (c * dx + s * dy, -s * dx + c * dy, dirs[..., 2])
    return _box_slab(o_local, d_local, half)


def intersect_box(scene_boxes, j: int, origin: np.ndarray, dirs: np.ndarray, hits: Hits, t_min=None) -> None:
    """Intersect rays ``dirs`` (any shape (...,3)) with box ``j``; update ``hits`` in place."""
    t, ok, face = box_hit(scene_boxes.centre[j], scene_boxes.yaw[j], scene_boxes.half[j], origin, dirs)
    better = ok & (t < hits.t)
    if t_min is not None:
        better &= t > t_min
    if better.any():
        hits.t[better] = t[better]
        hits.kind[better] = BOX
        hits.index[better] = j
        hits.face[better] = face[better]


def intersect_sphere(spheres, k: int, origin: np.ndarray, dirs: np.ndarray, hits: Hits, t_min=None) -> None:
    rel = origin - spheres.centre[k]
    b = dirs[..., 0] * rel[..., 0] + dirs[..., 1] * rel[..., 1] + dirs[..., 2] * rel[..., 2]
    cterm = (rel * rel).sum(-1) - spheres.radius[k] ** 2
    disc = b * b - cterm
    ok = disc >= 0
    t = -b - np.sqrt(np.where(ok, disc, 0.0))
    better = ok & (t > _EPS) & (t < hits.t)
    if t_min is not None:
        better &= t > t_min
    if better.any():
        hits.t[better] = t[better]
        hits.kind[better] = SPHERE
        hits.index[better] = k


def _box_corners(boxes) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)
    local = signs[None] * boxes.half[:, None, :]  # (M,8,3)
    c, s = np.cos(boxes.yaw)[:, None], np.sin(boxes.yaw)[:, None]
    wx = c * local[..., 0] - s * local[..., 1]
    wy = s * local[..., 0] + c * local[..., 1]
    return np.stack([wx, wy, local[..., 2]], -1) + boxes.centre[:, None, :]


def _screen_rects(
    corners: np.ndarray,
    t_cam_world: np.ndarray,
    k: np.ndarray,
    width: int,
    height: int,
    max_distance: float,
    origin: np.ndarray,
    radius: np.ndarray,
):
    """Pixel rectangles ``(index, x0, x1, y0, y1)`` that contain each visible object's projection."""
    centre_dist = np.linalg.norm(corners.mean(1) - origin, axis=1)
    near = np.flatnonzero(centre_dist - radius <= max_distance)
    if len(near) == 0:
        return []
    pc = corners[near] @ t_cam_world[:3, :3].T + t_cam_world[:3, 3]  # (m,8,3) camera frame
    z = pc[..., 2]
    in_front = (z > 0.05).all(1)
    straddle = (z > 0.05).any(1) & ~in_front
    zs = np.where(z > 0.05, z, 1.0)
    u = k[0, 0] * pc[..., 0] / zs + k[0, 2]
    v = k[1, 1] * pc[..., 1] / zs + k[1, 2]
    x0 = np.clip(np.floor(u.min(1)), 0, width).astype(int)
    x1 = np.clip(np.ceil(u.max(1)) + 1, 0, width).astype(int)
    y0 = np.clip(np.floor(v.min(1)), 0, height).astype(int)
    y1 = np.clip(np.ceil(v.max(1)) + 1, 0, height).astype(int)
    # An object straddling the image plane may cover anything: test the whole image.
    x0[straddle], y0[straddle], x1[straddle], y1[straddle] = 0, 0, width, height
    keep = (in_front | straddle) & (x1 > x0) & (y1 > y0)
    return [(int(near[i]), x0[i], x1[i], y0[i], y1[i]) for i in np.flatnonzero(keep)]


def camera_rays(k: np.ndarray, t_world_cam: np.ndarray, width: int, height: int) -> np.ndarray:
    """Unit ray directions in the world frame through pixel centres, shape (H, W, 3), float32."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x = (u - k[0, 2]) / k[0, 0]
    y = (v - k[1, 2]) / k[1, 1]
    d_cam = np.stack([x, y, np.ones_like(x)], -1)
    d_cam /= np.linalg.norm(d_cam, axis=-1, keepdims=True)
    return (d_cam @ t_world_cam[:3, :3].T).astype(np.float32)


def trace_camera(
    scene: Scene,
    k: np.ndarray,
    t_world_cam: np.ndarray,
    width: int,
    height: int,
    max_distance: float,
    include_ground: bool = True,
    t_min: np.ndarray | None = None,
    mirrored: bool = False,
    mirror_z: float = 0.0,
) -> tuple[np.ndarray, Hits]:
    """Cast one ray per pixel; returns (ray directions (H,W,3), hits).

    ``mirrored`` traces the scene reflected in the horizontal plane ``z = mirror_z`` (for wet-road
    reflections); then only hits beyond ``t_min`` (the road hit) count.
    """
    origin = t_world_cam[:3, 3].astype(np.float64)
    dirs = camera_rays(k, t_world_cam, width, height)
    hits = _new_hits((height, width))
    if include_ground:
        intersect_ground(scene, origin, dirs, hits, max_distance)
    boxes = scene.boxes.mirrored(mirror_z) if mirrored else scene.boxes
    spheres = scene.spheres.mirrored(mirror_z) if mirrored else scene.spheres
    t_cam_world = np.linalg.inv(t_world_cam)
    if len(boxes):
        corners = _box_corners(boxes)
        radius = np.linalg.norm(boxes.half, axis=1)
        for j, x0, x1, y0, y1 in _screen_rects(corners, t_cam_world, k, width, height, max_distance, origin, radius):
            sub = Hits(hits.t[y0:y1, x0:x1], hits.kind[y0:y1, x0:x1], hits.index[y0:y1, x0:x1], hits.face[y0:y1, x0:x1])
            intersect_box(boxes, j, origin, dirs[y0:y1, x0:x1], sub, None if t_min is None else t_min[y0:y1, x0:x1])
    if len(spheres):
        r = spheres.radius[:, None, None]
        cube = (
            spheres.centre[:, None, :]
            + r * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)[None]
        )
        for k_, x0, x1, y0, y1 in _screen_rects(
            cube, t_cam_world, k, width, height, max_distance, origin, spheres.radius * 1.8
        ):
            sub = Hits(hits.t[y0:y1, x0:x1], hits.kind[y0:y1, x0:x1], hits.index[y0:y1, x0:x1], hits.face[y0:y1, x0:x1])
            intersect_sphere(
                spheres, k_, origin, dirs[y0:y1, x0:x1], sub, None if t_min is None else t_min[y0:y1, x0:x1]
            )
    far = hits.t > max_distance
    hits.t[far] = np.inf
    hits.kind[far] = SKY
    return dirs, hits


def rays_near(centre: np.ndarray, radius: float, origin: tuple, dirs: tuple) -> np.ndarray:
    """Indices of the rays passing within ``radius`` of ``centre`` ahead of their origin (a bounding-sphere
    test, so only they need the exact test).  ``origin`` and ``dirs`` (unit) are given as float32 component
    triples ``(x, y, z)`` of shape () or (N,) each."""
    rx, ry, rz = (np.float32(c) - o for c, o in zip(centre, origin))
    along = rx * dirs[0] + ry * dirs[1] + rz * dirs[2]
    miss2 = rx * rx + ry * ry + rz * rz - along * along
    r = np.float32(radius)
    return np.flatnonzero((miss2 <= r * r) & (along > -r))


def components(a: np.ndarray) -> tuple:
    """float32 ``(x, y, z)`` arrays of (..., 3) points or vectors, each contiguous."""
    a = np.asarray(a, np.float32).reshape(-1, 3) if np.ndim(a) > 1 else np.asarray(a, np.float32)
    return tuple(np.ascontiguousarray(a[..., i]) for i in range(3))


def _intersect_box_subset(boxes, j: int, origin: np.ndarray, dirs: np.ndarray, hits: Hits, idx: np.ndarray):
    """:func:`intersect_box` on the flat rays ``idx`` only."""
    o = origin if origin.ndim == 1 else origin[idx]
    t, ok, face = box_hit(boxes.centre[j], boxes.yaw[j], boxes.half[j], o, dirs[idx])
    better = ok & (t < hits.t[idx])
    if better.any():
        sel = idx[better]
        hits.t[sel] = t[better]
        hits.kind[sel] = BOX
        hits.index[sel] = j
        hits.face[sel] = face[better]


def trace_rays(scene: Scene, origin: np.ndarray, dirs: np.ndarray, max_range: float) -> Hits:
    """Cast rays (N,3) from one origin (3,) or one origin per ray (N,3) (lidars); objects farther than
    ``max_range`` from every origin are skipped, and each object is tested exactly only against the rays
    that pass its bounding sphere (:func:`rays_near`)."""
    origin = np.asarray(origin, np.float64)
    dirs = np.asarray(dirs, np.float32)
    hits = _new_hits(dirs.shape[:-1])
    intersect_ground(scene, origin, dirs, hits, max_range)
    pts = origin.reshape(-1, 3)
    centre, spread = pts.mean(0), float(np.linalg.norm(pts - pts.mean(0), axis=1).max())
    boxes, spheres = scene.boxes, scene.spheres
    o32, d32 = components(origin), components(dirs)
    if len(boxes):
        radius = np.linalg.norm(boxes.half, axis=1)
        reach = np.linalg.norm(boxes.centre - centre, axis=1) - radius - spread
        for j in np.flatnonzero(reach < max_range):
            idx = rays_near(boxes.centre[j], float(radius[j]), o32, d32)
            if idx.size:
                _intersect_box_subset(boxes, int(j), origin, dirs, hits, idx)
    if len(spheres):
        reach = np.linalg.norm(spheres.centre - centre, axis=1) - spheres.radius - spread
        for k in np.flatnonzero(reach < max_range):
            idx = rays_near(spheres.centre[k], float(spheres.radius[k]) + 1e-3, o32, d32)
            if idx.size:
                sub = Hits(hits.t[idx], hits.kind[idx], hits.index[idx], hits.face[idx])
                intersect_sphere(spheres, int(k), origin if origin.ndim == 1 else origin[idx], dirs[idx], sub)
                hits.t[idx], hits.kind[idx], hits.index[idx] = sub.t, sub.kind, sub.index
    far = hits.t > max_range
    hits.t[far] = np.inf
    hits.kind[far] = SKY
    return hits
