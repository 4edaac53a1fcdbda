"""Lay out a route: street sections of random types between junctions, turns and slopes.

Walking along ``x``: sections of ``section_length_m`` end at junctions (side streets on one side, or both
with ``cross_junction_probability``); each section draws a street type by weight among the types other
than the previous section's (the street changes character at every junction) and, for a type with an open
side, which side is open.  A section holds a turn with
``turn_probability`` (heading change ``turn_angle_deg`` at radius ``turn_radius_m``, away from the
junctions so side streets meet straight road; its sign keeps ``|heading| <= max_heading_deg``).
The ground follows constant grades (``|g| <= max_grade``, pieces of ``grade_length_m``) joined by
parabolic vertical curves of ``vertical_curve_m``.  Every draw comes from one ``rng``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pipeline.config.synth import StreetTypeConfig, WorldConfig
from pipeline.synthetic.road import ASPHALT, GRASS, PAVEMENT, Junctions, Road

GUTTER_M = 0.25  # asphalt between the parking strip (or the outer lane) and the kerb
TURN_CLEARANCE_M = 12.0  # straight road kept between a turn and a junction's side-street band
_FILL = {"grass": GRASS, "paved": PAVEMENT}
_OPEN_FILL = {"square": PAVEMENT, "car_park": ASPHALT, "park": GRASS}


@dataclass(frozen=True)
class Section:
    """A street section ``[x0, x1)`` (abscissae of the junction centres that bound it)."""

    x0: float
    x1: float
    kind: str  # the street type's name
    street: StreetTypeConfig  # with the world-level building ranges filled in
    open_side: int  # -1 right, +1 left, 0 none
    half_width: float
    pavement: tuple[float, float]  # right, left
    lamp_sides: tuple[int, ...]  # which sides carry lamps (-1, +1)

    def fill(self, side: int) -> int:
        if side == self.open_side:
            return _OPEN_FILL[self.street.open_side]
        return _FILL[self.street.verge]


@dataclass(frozen=True)
class Layout:
    road: Road
    sections: tuple[Section, ...]


def resolved_type(world: WorldConfig, street: StreetTypeConfig) -> StreetTypeConfig:
    """The type with its null building ranges taken from the world level."""
    fields = ("building_setback_m", "building_width_m", "building_depth_m", "building_height_m", "building_gap_m")
    return dataclasses.replace(street, **{f: getattr(street, f) or getattr(world, f) for f in fields})


def _sections(cfg: WorldConfig, rng: np.random.Generator, x0: float, x1: float) -> list[Section]:
    names = sorted(cfg.street_types)
    weights = np.array([cfg.street_types[n].weight for n in names], np.float64)
    out = []
    x = x0
    while x < x1:
        length = rng.uniform(*cfg.section_length_m)
        w = weights.copy()
        if out and (w > 0).sum() > 1:
            w[names.index(out[-1].kind)] = 0.0  # the street changes character at every junction
        name = names[int(rng.choice(len(names), p=w / w.sum()))]
        street = resolved_type(cfg, cfg.street_types[name])
        open_side = int(rng.choice((-1, 1))) if street.open_side != "none" else 0
        half_width = street.lanes_per_direction * cfg.lane_width_m + street.parking_m + GUTTER_M
        pavement = (float(rng.uniform(*street.pavement_m)), float(rng.uniform(*street.pavement_m)))
        lamp_sides = (-1, 1) if street.lamp_sides == 2 else (int(rng.choice((-1, 1))),)
        out.append(Section(x, x + length, name, street, open_side, half_width, pavement, lamp_sides))
        x += length
    return out


def _junctions(cfg: WorldConfig, rng: np.random.Generator, sections: list[Section]) -> Junctions:
    xs = np.array([s.x0 for s in sections[1:]], np.float64)
    n = len(xs)
    both = rng.uniform(size=n) < cfg.cross_junction_probability
    one_left = rng.uniform(size=n) < 0.5
    sides = np.stack([both | ~one_left, both | one_left], -1)
    return Junctions(
        x=xs,
        half_width=rng.uniform(*cfg.side_street_half_width_m, n),
        pavement=rng.uniform(*cfg.side_street_pavement_m, n),
        sides=sides,
        length=rng.uniform(*cfg.side_street_length_m, n),
    )


def _heading_knots(cfg: WorldConfig, rng: np.random.Generator, sections: list[Section], junctions: Junctions):
    """Knots of the piecewise-linear heading: straight at junctions, turns inside sections."""
    max_th = np.radians(cfg.max_heading_deg)
    xs, ths = [sections[0].x0], [float(rng.uniform(-0.3, 0.3) * max_th)]
    band = {float(x): float(w) for x, w in zip(junctions.x, junctions.half_width + junctions.pavement)}
    for s in sections:
        if rng.uniform() >= cfg.turn_probability:
            continue
        start = s.x0 + band.get(s.x0, 0.0) + TURN_CLEARANCE_M
        end = s.x1 - band.get(s.x1, 0.0) - TURN_CLEARANCE_M
        angle = np.radians(rng.uniform(*cfg.turn_angle_deg)) * rng.choice((-1.0, 1.0))
        th = ths[-1]
        if abs(th + angle) > max_th:
            angle = -angle
        angle = float(np.clip(th + angle, -max_th, max_th) - th)
        # turn of radius R: arc length R |angle|, x-extent ~ arc * cos(mean heading)
        length_x = rng.uniform(*cfg.turn_radius_m) * abs(angle) * np.cos(th + angle / 2)
        if end - start < length_x or abs(angle) < 1e-3:
            continue
        a = start + rng.uniform(0, end - start - length_x)
        xs += [a, a + length_x]
        ths += [th, th + angle]
    xs.append(sections[-1].x1)
    ths.append(ths[-1])
    return np.asarray(xs), np.asarray(ths)


def _height_profile(cfg: WorldConfig, rng: np.random.Generator, x0: float, x1: float):
    """Pieces ``(start, a, b, q)``: grades joined by vertical curves; h(0) is near 0."""
    starts, coefs = [], []
    x, h, g = x0, 0.0, float(rng.uniform(-cfg.max_grade, cfg.max_grade))
    lv = cfg.vertical_curve_m
    while x < x1:
        length = rng.uniform(*cfg.grade_length_m)
        starts.append(x)
        coefs.append((h, g, 0.0))
        x, h = x + length, h + g * length
        g_next = float(rng.uniform(-cfg.max_grade, cfg.max_grade))
        q = (g_next - g) / (2 * lv)  # h' goes linearly from g to g_next over lv
        starts.append(x)
        coefs.append((h, g, q))
        x, h, g = x + lv, h + g * lv + q * lv * lv, g_next
    starts.append(x)
    coefs.append((h, g, 0.0))
    starts, coefs = np.asarray(starts), np.asarray(coefs)
    coefs[:, 0] -= np.interp(0.0, starts, coefs[:, 0])  # ground near z = 0 at the world origin
    return starts, coefs


def _width_knots(sections: list[Section], junctions: Junctions):
    """Half-width and pavement profiles: constant per section, linear across each junction band."""
    xs, hw, pv = [], [], []
    for i, s in enumerate(sections):
        lo = s.x0 + (junctions.half_width[i - 1] if i > 0 else 0.0)
        hi = s.x1 - (junctions.half_width[i] if i < len(junctions) else 0.0)
        for x in (lo, hi):
            xs.append(x)
            hw.append(s.half_width)
            pv.append(s.pavement)
    return np.asarray(xs), np.asarray(hw), np.asarray(pv)


def lay_out(cfg: WorldConfig, rng: np.random.Generator, x_range: tuple[float, float]) -> Layout:
    """Sections, junctions, turns and slopes covering ``x_range`` plus ``margin_m`` each side."""
    x0, x1 = x_range[0] - cfg.margin_m, x_range[1] + cfg.margin_m
    sections = _sections(cfg, rng, x0, x1)
    junctions = _junctions(cfg, rng, sections)
    heading_x, heading = _heading_knots(cfg, rng, sections, junctions)
    height_x, height_coef = _height_profile(cfg, rng, x0 - 300.0, sections[-1].x1 + 300.0)
    width_x, half_width, pavement = _width_knots(sections, junctions)
    road = Road(
        heading_knot_x=heading_x,
        heading_knot=heading,
        height_x=height_x,
        height_coef=height_coef,
        section_x=np.array([s.x0 for s in sections] + [sections[-1].x1]),
        section_fill=np.array([[s.fill(-1), s.fill(1)] for s in sections], np.int32),
        section_lanes=np.array([s.street.lanes_per_direction for s in sections], np.int32),
        width_x=width_x,
        half_width_at_knots=half_width,
        pavement_at_knots=pavement,
        junctions=junctions,
        kerb_height=cfg.kerb_height_m,
        lane_width=cfg.lane_width_m,
    )
    return Layout(road, tuple(sections))
