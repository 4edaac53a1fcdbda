"""From ray hits to surface attributes (point, normal, material, texture coordinates, albedo).

Albedo is a function of the surface point alone (world coordinates for the ground, face coordinates
for boxes, the 3-D point for foliage), never of the viewing ray.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.synthetic import world as W
from pipeline.synthetic.noise import cell_random, fbm, value_noise
from pipeline.synthetic.raytrace import BOX, GROUND, SPHERE, Hits


@dataclass
class Surface:
    """Attributes of the hit points (flattened to N points)."""

    point: np.ndarray  # (N,3) world
    normal: np.ndarray  # (N,3) unit
    material: np.ndarray  # (N,)
    albedo: np.ndarray  # (N,3) in [0,1]
    window_light: np.ndarray  # (N,) 1 where a facade window is lit (its interior light is on)
    head_lamp: np.ndarray  # (N,) 1 on the head-lamp lenses of vehicles that carry lights
    tail_lamp: np.ndarray  # (N,) 1 on their tail lamps
    lamp_head: np.ndarray  # (N,) on heads of working street lamps: 1 on the bottom (the refractor), 0.2 on the sides


def _frac(x):
    return x - np.floor(x)


def _asphalt(road, x, y, ad, seed):
    """Grey aggregate at several scales, repaired patches and painted lines."""
    grain = fbm(x * 1.7, y * 1.7, seed + 1, octaves=4) - 0.5
    fine = value_noise(x * 11.0, y * 11.0, seed + 2) - 0.5
    patch = fbm(x * 0.12, y * 0.12, seed + 3, octaves=2)
    g = 0.24 + 0.13 * grain + 0.07 * fine - 0.05 * (patch > 0.62)
    centre_dash = (ad < 0.08) & (_frac(x / 9.0) < 0.36)
    edge_line = np.abs(ad - road.edge_line_offset(x)) < 0.07
    paint = centre_dash | edge_line
    if paint.any():
        paint[paint] = fbm(x[paint] * 3.0, y[paint] * 3.0, seed + 4, octaves=2) > 0.25
    g = np.where(paint, 0.78 + 0.08 * grain, g)
    return np.stack([g, g, g * 1.04], -1)


def _pavement(x, y, seed):
    """Square slabs with joints."""
    slab = 1.25
    cx, cy = np.floor(x / slab), np.floor(y / slab)
    joint = (np.minimum(_frac(x / slab), 1 - _frac(x / slab)) < 0.025) | (
        np.minimum(_frac(y / slab), 1 - _frac(y / slab)) < 0.025
    )
    pv = 0.50 + 0.10 * (cell_random(cx, cy, seed + 5) - 0.5) + 0.12 * (fbm(x * 4, y * 4, seed + 6, 3) - 0.5)
    pv = np.where(joint, pv * 0.6, pv)
    return np.stack([pv, pv * 0.98, pv * 0.94], -1)


def _verge(x, y, seed):
    """Grass and gravel beyond the pavement."""
    n = fbm(x * 2.5, y * 2.5, seed + 7, 4)
    return np.stack([0.20 + 0.2 * n, 0.32 + 0.25 * n, 0.12 + 0.1 * n], -1)


def _kerb(x, y, z, seed):
    g = 0.60 + 0.12 * (fbm((x + y) * 3.0, z * 8.0, seed + 8, 3) - 0.5)
    return np.stack([g, g, g * 0.97], -1)


def _ground_albedo(scene, p, material, seed):
    """Albedo of ground points; each material's texture is evaluated on its own points only."""
    road = scene.road
    x, y = p[:, 0], p[:, 1]
    alb = np.zeros((len(p), 3), np.float32)
    d = road.lateral_offset(x, y).astype(np.float32)
    ad = np.abs(d)
    asphalt = material == W.ASPHALT
    kerb = material == W.KERB
    beyond = material == W.GRASS
    pavement = ~asphalt & ~kerb & ~beyond
    verge = ~asphalt & ~kerb & beyond
    for sel, texture in (
        (asphalt, lambda: _asphalt(road, x[asphalt], y[asphalt], ad[asphalt], seed)),
        (pavement, lambda: _pavement(x[pavement], y[pavement], seed)),
        (verge, lambda: _verge(x[verge], y[verge], seed)),
        (kerb, lambda: _kerb(x[kerb], y[kerb], p[kerb, 2], seed)),
    ):
        if sel.any():
            alb[sel] = texture()
    return alb, d


def _facade_albedo(boxes, idx, face, uv, local_z_from_bottom):
    """Facades with floors of windows, doors and shop fronts; roofs dark."""
    colour = boxes.colour[idx]
    params = boxes.params[idx]
    seed = boxes.seed[idx]
    u, v = uv[:, 0], local_z_from_bottom
    floor_h, win_w, ratio, style = params[:, 0], params[:, 1], params[:, 2], params[:, 3]
    plaster = 0.82 + 0.30 * (fbm(u * 1.9, v * 1.9, 11, 4) - 0.5) + 0.12 * (value_noise(u * 9, v * 9, 12) - 0.5)
    brick_row = np.floor(v / 0.075)
    brick_u = (u + 0.11 * (brick_row % 2)) / 0.22
    mortar = (_frac(v / 0.075) < 0.14) | (_frac(brick_u) < 0.07)
    brick_var = 0.85 + 0.3 * cell_random(np.floor(brick_u), brick_row, 13)
    is_brick = style < 0.4
    shade = np.where(is_brick, np.where(mortar, 1.25, brick_var), plaster)
    alb = np.clip(colour * shade[:, None], 0, 1)
    ix, iy = np.floor(u / win_w), np.floor(v / floor_h)
    fu, fv = _frac(u / win_w), _frac(v / floor_h)
    width_u = boxes.half[idx, np.where(face < 2, 1, 0)] * 2  # facade length along u
    interior = (u > 0.7) & (u < width_u - 0.7)
    win = interior & (np.abs(fu - 0.5) < ratio) & (fv > 0.32) & (fv < 0.84) & (iy >= 1)
    shop = interior & (style > 0.7) & (iy == 0) & (np.abs(fu - 0.5) < 0.42) & (fv > 0.12) & (fv < 0.78)
    door = interior & (iy == 0) & (cell_random(ix, iy, 14) < 0.25) & (np.abs(fu - 0.5) < 0.16) & (fv < 0.7)
    frame = (win | shop) & (
        (np.abs(np.abs(fu - 0.5) - ratio) < 0.035 / win_w * 2) | (np.abs(fv - 0.32) < 0.02) | (np.abs(fv - 0.84) < 0.02)
    )
    glass = 0.08 + 0.14 * cell_random(ix, iy + 1000 * (face % 2), 15)
    glass_rgb = np.stack([glass, glass * 1.05, glass * 1.18], -1)
    alb = np.where((win | shop)[:, None], glass_rgb, alb)
    alb = np.where(frame[:, None], 0.82, alb)
    alb = np.where(door[:, None], np.array([0.30, 0.18, 0.10], np.float32) * (0.8 + 0.4 * plaster[:, None] - 0.3), alb)
    roof = face == 5
    rg = 0.22 + 0.1 * (fbm(uv[:, 0] * 2, uv[:, 1] * 2, 16, 3) - 0.5)
    alb = np.where(roof[:, None], np.stack([rg, rg, rg], -1), alb)
    lit = (win | shop) & ~roof & (cell_random(ix + 7 * seed % 97, iy + 3 * (face % 2), 17) < 0.33)
    return alb.astype(np.float32), lit.astype(np.float32)


def surfaces(
    scene, points: np.ndarray, hits: Hits, mask: np.ndarray, mirrored: bool = False, mirror_z: float = 0.0
) -> Surface:
    """Attributes of the hit points ``points`` (N,3) selected by ``mask`` from ``hits``.

    With ``mirrored`` the points come from the scene reflected in the plane ``z = mirror_z``; they are mapped back
    to the real surfaces so that a reflection shows the colour of what it reflects.
    """
    kind = hits.kind[mask]
    index = hits.index[mask]
    face = hits.face[mask].astype(np.int64)
    p = points.astype(np.float64).copy()
    if mirrored:
        p[:, 2] = 2 * mirror_z - p[:, 2]
        face = np.where(face >= 4, 9 - face, face)  # -z <-> +z
    n = len(p)
    normal = np.zeros((n, 3), np.float32)
    material = np.zeros(n, np.int32)
    albedo = np.zeros((n, 3), np.float32)
    window_light = np.zeros(n, np.float32)
    head_lamp = np.zeros(n, np.float32)
    tail_lamp = np.zeros(n, np.float32)
    lamp_head = np.zeros(n, np.float32)
    world_seed = 1234

    g = kind == GROUND
    if g.any():
        mat = index[g]
        alb, d = _ground_albedo(scene, p[g], mat, world_seed)
        nrm = scene.road.ground_normal(p[g][:, 0]).astype(np.float32)  # h(X): tilted on slopes
        kerb = mat == W.KERB
        if kerb.any():
            th = scene.road.heading(p[g][kerb, 0])
            side = np.sign(d[kerb])  # kerb face looks towards the road centre
            nrm[kerb] = np.stack([side * np.sin(th), -side * np.cos(th), np.zeros_like(th)], -1)
        normal[g], material[g], albedo[g] = nrm, mat, alb

    b = kind == BOX
    if b.any():
        boxes = scene.boxes
        j = index[b]
        f = face[b]
        c, s = np.cos(boxes.yaw[j]), np.sin(boxes.yaw[j])
        rel = p[b] - boxes.centre[j]
        lx = c * rel[:, 0] + s * rel[:, 1]
        ly = -s * rel[:, 0] + c * rel[:, 1]
        lz = rel[:, 2]
        half = boxes.half[j]
        axis = f // 2
        sign = np.where(f % 2 == 1, 1.0, -1.0)
        nl = np.zeros((len(j), 3))
        nl[np.arange(len(j)), axis] = sign
        normal[b] = np.stack([c * nl[:, 0] - s * nl[:, 1], s * nl[:, 0] + c * nl[:, 1], nl[:, 2]], -1)
        # Face coordinates: u along the face from its edge, v = height above the box bottom.
        u = np.where(axis == 0, ly + half[:, 1], lx + half[:, 0])
        v = np.where(axis == 2, ly + half[:, 1], lz + half[:, 2])
        uv = np.stack([u, v], -1)
        mat = boxes.material[j]
        material[b] = mat
        col = boxes.colour[j]
        sd = (boxes.seed[j] % 100003).astype(np.float64)
        tex = fbm(u * 3.0 + sd, v * 3.0, 21, 3)
        alb = col * (0.88 + 0.24 * (tex[:, None] - 0.5))
        fac = mat == W.FACADE
        if fac.any():
            fa, lit = _facade_albedo(boxes, j[fac], f[fac], uv[fac], v[fac])
            alb[fac] = fa
            wl = np.zeros(len(j), np.float32)
            wl[fac] = lit
            window_light[b] = wl
        glass = mat == W.CAR_GLASS
        if glass.any():
            roof = f[glass] == 5
            gl = np.where(
                roof[:, None], col[glass], np.array([0.07, 0.08, 0.10], np.float32) + 0.05 * tex[glass][:, None]
            )
            alb[glass] = gl
        tyre = mat == W.TYRE
        alb[tyre] = (0.05 + 0.04 * tex[tyre])[:, None]
        trunk = mat == W.TRUNK
        if trunk.any():
            bark = 0.6 + 0.7 * (fbm(u[trunk] * 5.0, v[trunk] * 1.2, 22, 4) - 0.2)
            alb[trunk] = col[trunk] * bark[:, None]
        # Working lamp heads glow (emissive > 0; dead lamps are dark): most on the refractor underneath.
        lamp = (mat == W.LAMP) & (boxes.emissive[j] > 0)
        lamp_head[b] = np.where(lamp, np.where(f == 4, 1.0, np.where(f == 5, 0.0, 0.2)), 0.0)
        # Head lamps on the front face and tail lamps on the back of cars that carry lights.
        on = (mat == W.CAR_BODY) & (boxes.emissive[j] > 0) & (axis == 0)
        on &= (np.abs(ly) > 0.45) & (np.abs(ly) < 0.80) & (lz > 0.0) & (lz < 0.18)
        head_lamp[b] = on & (f == 1)
        tail_lamp[b] = on & (f == 0)
        albedo[b] = np.clip(alb, 0, 1)

    sp = kind == SPHERE
    if sp.any():
        k = index[sp]
        centre = scene.spheres.centre[k]
        q = p[sp]
        normal[sp] = ((q - centre) / scene.spheres.radius[k][:, None]).astype(np.float32)
        material[sp] = scene.spheres.material[k]
        leaf = fbm(q[:, 0] * 2.6 + q[:, 2] * 1.7, q[:, 1] * 2.6 - q[:, 2] * 1.3, 31, 4)
        fine = value_noise(q[:, 0] * 9 + q[:, 2] * 5, q[:, 1] * 9 - q[:, 2] * 4, 32)
        shade = 0.45 + 0.9 * (leaf - 0.35) + 0.35 * (fine - 0.5)
        albedo[sp] = np.clip(scene.spheres.colour[k] * shade[:, None], 0, 1)

    return Surface(p.astype(np.float32), normal, material, albedo, window_light, head_lamp, tail_lamp, lamp_head)
