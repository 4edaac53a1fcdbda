"""The static street: buildings, side streets, street lamps, trees and parking slots along a laid-out road.

Per section (:mod:`.layout`) and side: a row of buildings at the type's setback behind the pavement (on an
open side: behind the square or car park; none beside a park), street trees, lamps at irregular spacing
on the type's lamp sides (a share of them dead: no light, emissive 0), and parking slots (kerbside where
the type has a parking strip, rows of bays in a car park).  Building rows leave a gap where a side street
leaves the road, and each side street is lined by its own buildings, facing it.  Rows are walked in arc
length along the centre line.  Buildings stand on the local ground: a box's bottom is sunk below the
lowest ground point of its footprint, its roof is its height above the pavement at its front.
"""

from __future__ import annotations

import numpy as np

from pipeline.config.synth import WorldConfig
from pipeline.synthetic import world as W
from pipeline.synthetic.layout import Layout, Section, lay_out
from pipeline.synthetic.road import Road

FOUNDATION_M = 0.4  # buildings reach this far below the lowest ground point of their footprint
SIDE_ROW_START_M = 18.0  # side-street rows start this far beyond the main road's pavement (corner buildings)
PARKING_SLOT_M = 5.6  # kerbside slot length
BAY_WIDTH_M, BAY_ROW_PITCH_M = 2.6, 8.0  # car-park bays: width, and distance between bay rows
PARK_TREES_PER_M2 = 1.0 / 260.0
SQUARE_TREES_PER_M2 = 1.0 / 700.0
POLE_COLOUR = (0.25, 0.26, 0.28)

FACADE_PALETTE = np.array(
    [
        [0.55, 0.30, 0.22],
        [0.72, 0.64, 0.50],
        [0.60, 0.60, 0.58],
        [0.80, 0.78, 0.72],
        [0.45, 0.40, 0.36],
        [0.66, 0.52, 0.38],
        [0.35, 0.38, 0.42],
    ],
    np.float32,
)


class _Collect:
    """Boxes, foliage spheres, working lamps and parking slots being laid out."""

    def __init__(self):
        self.boxes = W.BoxList()
        self.spheres: list[tuple] = []
        self.lamps: list[tuple] = []
        self.slots: list[tuple] = []  # (x, y, z, yaw, probability)


def _footprint_base(road: Road, cx, cy, yaw, hx, hy) -> float:
    """Lowest ground (carriageway) height under a yaw-oriented rectangle's corners and centre."""
    c, s = np.cos(yaw), np.sin(yaw)
    xs = [cx] + [cx + c * sx * hx - s * sy * hy for sx in (-1, 1) for sy in (-1, 1)]
    return float(np.min(road.height(np.asarray(xs))))


def add_building(out: _Collect, road: Road, rng, cx, cy, yaw, half_along, half_depth, height, front_z) -> None:
    """A facade box centred at (cx, cy) standing on the ground; roof ``height`` above ``front_z``."""
    bottom = _footprint_base(road, cx, cy, yaw, half_along, half_depth) - FOUNDATION_M
    top = front_z + height
    colour = FACADE_PALETTE[rng.integers(len(FACADE_PALETTE))] * rng.uniform(0.85, 1.1)
    floor_h, window_w = rng.uniform(2.9, 3.6), rng.uniform(2.2, 3.8)
    out.boxes.add(
        (cx, cy, (top + bottom) / 2),
        float(yaw),
        (half_along, half_depth, (top - bottom) / 2),
        W.FACADE,
        np.clip(colour, 0, 1),
        params=(floor_h, window_w, rng.uniform(0.25, 0.45), rng.uniform()),
        seed=int(rng.integers(1 << 30)),
    )


def add_tree(out: _Collect, rng, x, y, ground_z) -> None:
    trunk_h = rng.uniform(2.2, 3.4)
    out.boxes.add(
        (x, y, ground_z + trunk_h / 2 - 0.2),
        rng.uniform(0, np.pi),
        (0.14, 0.14, trunk_h / 2 + 0.2),
        W.TRUNK,
        (0.35, 0.24, 0.15),
        seed=int(rng.integers(1 << 30)),
    )
    r = rng.uniform(1.3, 2.4)
    colour = np.array([0.18, 0.38, 0.12]) * rng.uniform(0.8, 1.2)
    out.spheres.append(((x, y, ground_z + trunk_h + 0.7 * r), r, colour, int(rng.integers(1 << 30))))


def add_lamp(out: _Collect, road: Road, x: float, side: int, working: bool) -> None:
    """Pole on the pavement by the kerb, arm over the road, head; a dead lamp has no light."""
    d_pole = side * (float(road.half_width(x)) + 0.45)
    px, py = road.place(x, d_pole)
    z = float(road.height(px)) + road.kerb_height
    yaw = float(road.heading(x))
    out.boxes.add((px, py, z + 3.0), yaw, (0.09, 0.09, 3.0), W.POLE, POLE_COLOUR)
    hx, hy = road.place(x, d_pole - side * 0.9)
    out.boxes.add((hx, hy, z + 5.95), yaw, (0.12, 0.9, 0.05), W.POLE, POLE_COLOUR)
    lx, ly = road.place(x, d_pole - side * 1.5)
    out.boxes.add((lx, ly, z + 5.85), yaw, (0.3, 0.16, 0.07), W.LAMP, (0.85, 0.85, 0.8), emissive=float(working))
    if working:
        out.lamps.append((float(lx), float(ly), z + 5.7))


def _junction_arcs(road: Road, side: int) -> list[tuple[float, float]]:
    """(arc position, half-width of the side street + its pavement) of the side streets on ``side``."""
    jn = road.junctions
    col = 1 if side > 0 else 0
    return [(float(road.arc(x)), float(w + p))
            for x, w, p, has in zip(jn.x, jn.half_width, jn.pavement, jn.sides[:, col]) if has]


def _free(a: float, half: float, blocked: list[tuple[float, float]], pad: float) -> bool:
    """Is the arc interval ``[a - half, a + half]`` clear of the side streets (plus ``pad``)?"""
    return all(abs(a - aj) >= half + w + pad for aj, w in blocked)


def _building_row(out, road, rng, section: Section, side: int, front_offset: float, blocked) -> None:
    """Buildings along the section, their fronts ``front_offset`` metres beyond the kerb line."""
    st = section.street
    a, a_end = float(road.arc(section.x0)), float(road.arc(section.x1))
    a += rng.uniform(0, 4.0)
    while a < a_end:
        width = rng.uniform(*st.building_width_m)
        if a + width > a_end:
            break
        centre = a + width / 2
        if not _free(centre, width / 2, blocked, 1.0):
            a += 2.0
            continue
        depth = rng.uniform(*st.building_depth_m)
        x = float(road.x_at_arc(centre))
        w = float(road.half_width(x))
        d = side * (w + front_offset + depth / 2)
        cx, cy = road.place(x, d)
        fx, _ = road.place(x, side * (w + front_offset))
        front_z = float(road.height(fx)) + road.kerb_height
        add_building(out, road, rng, float(cx), float(cy), float(road.heading(x)), width / 2, depth / 2,
                     rng.uniform(*st.building_height_m), front_z)
        a += width + rng.uniform(*st.building_gap_m)


def _street_trees(out, road, rng, section: Section, side: int, blocked) -> None:
    lo, hi = section.street.tree_spacing_m
    pav = section.pavement[0 if side < 0 else 1]
    if hi <= 0 or pav < 1.6:
        return
    a, a_end = float(road.arc(section.x0)) + rng.uniform(0, hi), float(road.arc(section.x1))
    while a < a_end:
        if _free(a, 2.5, blocked, 0.0):
            x = float(road.x_at_arc(a))
            tx, ty = road.place(x, side * (float(road.half_width(x)) + 0.65 * pav))
            add_tree(out, rng, float(tx), float(ty), float(road.height(tx)) + road.kerb_height)
        a += rng.uniform(lo, hi)


def _scattered_trees(out, road, rng, section: Section, side: int, q0: float, q1: float, density: float,
                     blocked) -> None:
    """Trees at random on the open side between offsets q0 and q1 beyond the kerb line."""
    a0, a1 = float(road.arc(section.x0)), float(road.arc(section.x1))
    for _ in range(rng.poisson(density * (a1 - a0) * max(q1 - q0, 0.0))):
        a = rng.uniform(a0, a1)
        q = rng.uniform(q0, q1)
        if not _free(a, 3.0, blocked, 0.0):
            continue
        x = float(road.x_at_arc(a))
        tx, ty = road.place(x, side * (float(road.half_width(x)) + q))
        add_tree(out, rng, float(tx), float(ty), float(road.height(tx)) + road.kerb_height)


def _lamps(out, road, rng, cfg: WorldConfig, section: Section, side: int, blocked) -> None:
    lo, hi = section.street.lamp_spacing_m
    a, a_end = float(road.arc(section.x0)) + rng.uniform(0, hi), float(road.arc(section.x1))
    while a < a_end:
        if _free(a, 0.5, blocked, 1.0):
            add_lamp(out, road, float(road.x_at_arc(a)), side, bool(rng.uniform() >= cfg.lamp_dead_probability))
        a += rng.uniform(lo, hi)


def _slot(out: _Collect, road: Road, x: float, d: float, yaw_offset: float, raised: bool, probability: float):
    px, py = road.place(x, d)
    z = float(road.height(px)) + (road.kerb_height if raised else 0.0)
    out.slots.append((float(px), float(py), z, float(road.heading(x)) + yaw_offset, probability))


def _kerbside_slots(out, road, section: Section, side: int, blocked) -> None:
    st = section.street
    if st.parking_m <= 0:
        return
    a, a_end = float(road.arc(section.x0)) + 3.0, float(road.arc(section.x1))
    while a < a_end:
        if _free(a, PARKING_SLOT_M / 2, blocked, 5.0):
            x = float(road.x_at_arc(a))
            d = side * (float(road.half_width(x)) - 0.25 - st.parking_m / 2)
            _slot(out, road, x, d, 0.0, False, st.parked_car_probability)
        a += PARKING_SLOT_M


def _car_park_slots(out, road, section: Section, side: int, q0: float, q1: float, blocked) -> None:
    st = section.street
    a0, a1 = float(road.arc(section.x0)) + 4.0, float(road.arc(section.x1)) - 4.0
    q = q0 + 3.0
    while q < q1 - 3.0:
        a = a0
        while a < a1:
            if _free(a, BAY_WIDTH_M, blocked, 2.0):
                x = float(road.x_at_arc(a))
                _slot(out, road, x, side * (float(road.half_width(x)) + q), np.pi / 2, True, st.parked_car_probability)
            a += BAY_WIDTH_M
        q += BAY_ROW_PITCH_M


def _section_side(out, road, rng, cfg: WorldConfig, section: Section, side: int) -> None:
    st = section.street
    blocked = _junction_arcs(road, side)
    pav = section.pavement[0 if side < 0 else 1]
    _kerbside_slots(out, road, section, side, blocked)
    if side in section.lamp_sides:
        _lamps(out, road, rng, cfg, section, side, blocked)
    if side == section.open_side:
        depth = rng.uniform(*st.open_depth_m)
        if st.open_side == "park":
            _scattered_trees(out, road, rng, section, side, pav + 2.0, pav + depth, PARK_TREES_PER_M2, blocked)
            return
        if st.open_side == "car_park":
            _car_park_slots(out, road, section, side, pav, pav + depth, blocked)
        else:
            _scattered_trees(out, road, rng, section, side, pav + 3.0, pav + depth - 3.0, SQUARE_TREES_PER_M2,
                             blocked)
        _building_row(out, road, rng, section, side, pav + depth, blocked)
        return
    _street_trees(out, road, rng, section, side, blocked)
    _building_row(out, road, rng, section, side, pav + rng.uniform(*st.building_setback_m), blocked)


def _side_street_rows(out, road: Road, rng, layout: Layout) -> None:
    """Buildings lining each side street, facing it (rows along the street's axis, both sides)."""
    jn = road.junctions
    for j in range(len(jn)):
        x = float(jn.x[j])
        section = layout.sections[j + 1]
        st = section.street
        th = float(road.heading(x))
        along = np.array([np.cos(th), np.sin(th)])
        cx, cy = road.place(x, 0.0)
        for col, side in ((0, -1), (1, 1)):
            if not jn.sides[j, col]:
                continue
            out_dir = side * np.array([-np.sin(th), np.cos(th)])
            w = float(road.half_width(x))
            q, q_end = w + section.pavement[col] + SIDE_ROW_START_M, w + float(jn.length[j])
            for e in (-1.0, 1.0):
                qq = q + rng.uniform(0, 4.0)
                while qq < q_end:
                    width = rng.uniform(*st.building_width_m)
                    depth = rng.uniform(*st.building_depth_m)
                    off = float(jn.half_width[j] + jn.pavement[j]) + rng.uniform(*st.building_setback_m)
                    centre = np.array([cx, cy]) + out_dir * (qq + width / 2) + along * e * (off + depth / 2)
                    front = np.array([cx, cy]) + out_dir * (qq + width / 2) + along * e * off
                    front_z = float(road.height(front[0])) + road.kerb_height
                    yaw = th + np.pi / 2
                    add_building(out, road, rng, float(centre[0]), float(centre[1]), yaw, width / 2, depth / 2,
                                 rng.uniform(*st.building_height_m), front_z)
                    qq += width + rng.uniform(*st.building_gap_m)


def build_street(cfg: WorldConfig, seed: int, x_range: tuple[float, float]) -> W.Street:
    """Lay out a street along ``x`` in ``x_range`` (metres) from one seed, deterministically."""
    rng = np.random.default_rng(seed)
    layout = lay_out(cfg, rng, x_range)
    road = layout.road
    out = _Collect()
    for section in layout.sections:
        for side in (-1, 1):
            _section_side(out, road, rng, cfg, section, side)
    _side_street_rows(out, road, rng, layout)
    spheres = W.Spheres(
        np.asarray([s[0] for s in out.spheres], np.float64).reshape(-1, 3),
        np.asarray([s[1] for s in out.spheres], np.float64),
        np.full(len(out.spheres), W.FOLIAGE, np.int32),
        np.asarray([s[2] for s in out.spheres], np.float32).reshape(-1, 3),
        np.asarray([s[3] for s in out.spheres], np.int64),
    )
    slots = np.asarray(out.slots, np.float64).reshape(-1, 5)
    parking = W.ParkingSlots(slots[:, :3], slots[:, 3], slots[:, 4])
    lamps = np.asarray(out.lamps, np.float64).reshape(-1, 3)
    return W.Street(road, out.boxes.build(), spheres, lamps, parking, layout.sections, seed)
