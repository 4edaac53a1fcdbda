"""Road users of one traversal of a street: parked vehicles, moving vehicles, cyclists, pedestrians and
the vehicle ahead in the ego lane.  Drawn from a traversal's own seed, so the day and the night run of a
route (or the scenes of one nuScenes street) share buildings and lamps but not cars.

Motion: a road user at arc position ``s0`` at ``tau = 0`` moves at signed arc speed ``v`` (positive
along increasing ``x``), ``s(tau) = s0 + v tau``, at lateral offset ``d``; it exists while its abscissa is
in its lane's span ``[x_lo, x_hi]`` (outer lanes, cycle space and pavements end at junctions, where they
turn off).  Traffic keeps to the lanes of its side: with ``side`` = +1 (left-hand traffic) the ego
direction uses ``d > 0``.  Lanes: inner lanes at ``+-lane/2`` (both directions, the whole route), outer
lanes at ``+-1.5 lane`` on two-lane sections, cyclists just inside the kerb where there is no parking,
pedestrians on the pavements at walking speed.

The vehicle ahead (:class:`Leads`): episodes in which a vehicle joins the ego lane ``far`` metres ahead,
closes in (gap rate at most ``closing``, a smoothstep), keeps pace at a gap of ``gap`` metres (slowly
drifting by ``+-wobble`` of it: it moves with the ego, the classic case where self-supervised depth
sees no motion parallax), then pulls away and leaves; between episodes there is none.  Its position is
the ego's arc position plus the gap, in the ego's lane centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config.synth import TrafficConfig
from pipeline.synthetic import world as W
from pipeline.synthetic.road import Road
from pipeline.synthetic.trajectory import Drive

# Part geometry in the body frame (x forward, y left, z up, origin on the ground at the centre):
# (centre, half size, material).
_CAR = (
    ((0.0, 0.0, 0.70), (2.15, 0.88, 0.32), W.CAR_BODY),
    ((-0.25, 0.0, 1.25), (1.15, 0.78, 0.23), W.CAR_GLASS),
    ((0.0, 0.0, 0.22), (1.85, 0.84, 0.20), W.TYRE),
)
_VAN = (
    ((0.0, 0.0, 1.00), (2.55, 1.00, 0.60), W.CAR_BODY),
    ((-0.35, 0.0, 1.95), (2.15, 0.98, 0.35), W.CAR_BODY),
    ((1.75, 0.0, 1.85), (0.42, 0.93, 0.30), W.CAR_GLASS),
    ((0.0, 0.0, 0.24), (2.20, 0.96, 0.22), W.TYRE),
)
_BUS = (
    ((0.0, 0.0, 1.60), (5.75, 1.25, 1.30), W.CAR_BODY),
    ((0.0, 0.0, 2.15), (5.55, 1.27, 0.45), W.CAR_GLASS),
    ((0.0, 0.0, 0.32), (4.60, 1.18, 0.30), W.TYRE),
)
_CYCLIST = (
    ((0.0, 0.0, 0.42), (0.85, 0.05, 0.36), W.BIKE),
    ((0.05, 0.0, 0.85), (0.20, 0.15, 0.30), W.PERSON),
    ((0.0, 0.0, 1.35), (0.22, 0.20, 0.32), W.PERSON),
    ((0.05, 0.0, 1.80), (0.10, 0.09, 0.12), W.PERSON),
)
_PEDESTRIAN = (
    ((0.0, 0.0, 0.43), (0.12, 0.16, 0.43), W.PERSON),
    ((0.0, 0.0, 1.15), (0.13, 0.22, 0.30), W.PERSON),
    ((0.0, 0.0, 1.59), (0.10, 0.09, 0.12), W.PERSON),
)
KINDS = ("car", "van", "bus", "cyclist", "pedestrian")
CAR, VAN, BUS, CYCLIST, PEDESTRIAN = range(5)
PARTS = (_CAR, _VAN, _BUS, _CYCLIST, _PEDESTRIAN)
HALF_LENGTH = np.array([2.15, 2.55, 5.75, 0.85, 0.13])
LIGHT_HEIGHT = np.array([0.75, 0.95, 1.00, 0.0, 0.0])  # 0: no lights
AHEAD_LANE_HALF_M = 1.5  # "in the ego lane": lateral offset from the ego's lane centre below this

CAR_PALETTE = np.array(
    [
        [0.70, 0.05, 0.05],
        [0.05, 0.15, 0.55],
        [0.85, 0.85, 0.85],
        [0.08, 0.08, 0.08],
        [0.45, 0.47, 0.50],
        [0.10, 0.35, 0.15],
        [0.80, 0.60, 0.10],
    ],
    np.float32,
)
BUS_PALETTE = np.array([[0.75, 0.10, 0.10], [0.10, 0.25, 0.55], [0.85, 0.80, 0.20]], np.float32)
CLOTHES_PALETTE = np.array(
    [[0.10, 0.10, 0.12], [0.20, 0.25, 0.45], [0.55, 0.10, 0.10], [0.70, 0.68, 0.62], [0.30, 0.35, 0.25]], np.float32
)


@dataclass(frozen=True, eq=False)
class Movers:
    """Road users moving at constant speed along their lane (module docstring), arrays of length M."""

    kind: np.ndarray
    s0: np.ndarray
    speed: np.ndarray
    d: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    raised: np.ndarray  # on the pavement (kerb height above the road)
    colour: np.ndarray
    seed: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)

    @staticmethod
    def concat(parts: list["Movers"]) -> "Movers":
        return Movers(*(np.concatenate([getattr(p, f) for p in parts]) for f in Movers.__dataclass_fields__))


@dataclass(frozen=True, eq=False)
class Leads:
    """Episodes of a vehicle ahead in the ego lane (module docstring), arrays of length E."""

    kind: np.ndarray
    colour: np.ndarray
    seed: np.ndarray
    tau_start: np.ndarray  # joins the lane (at ``far`` ahead)
    hold_start: np.ndarray  # reaches its pace-keeping gap
    hold_end: np.ndarray
    tau_end: np.ndarray  # gone again (``far`` ahead)
    gap: np.ndarray
    wobble: np.ndarray  # relative gap drift amplitude
    wobble_period: np.ndarray
    wobble_phase: np.ndarray
    far: float
    drive: Drive

    def __len__(self) -> int:
        return len(self.kind)

    def gaps(self, taus) -> np.ndarray:
        """(E, T) distance ahead of the ego of each episode's vehicle; NaN where it is not there."""
        tau = np.atleast_1d(np.asarray(taus, np.float64))[None, :]
        ts, hs, he, te = (a[:, None] for a in (self.tau_start, self.hold_start, self.hold_end, self.tau_end))
        gap = self.gap[:, None] * (1 + self.wobble[:, None] * np.sin(2 * np.pi * tau / self.wobble_period[:, None]
                                                                   + self.wobble_phase[:, None]))
        closing = _smoothstep((tau - ts) / (hs - ts))
        opening = _smoothstep((tau - he) / (te - he))
        g = self.far + (gap - self.far) * closing + (self.far - gap) * opening
        return np.where((tau >= ts) & (tau <= te), g, np.nan)


@dataclass(frozen=True, eq=False)
class Traffic:
    parked: W.Boxes
    movers: Movers
    leads: Leads | None

    def states(self, road: Road, taus):
        """Per road user (movers, then leads) at each of ``taus`` (T,): ``(kind (K,), colour (K,3),
        seed (K,), px, py, z, yaw, active)``, the last five (K, T)."""
        tau = np.atleast_1d(np.asarray(taus, np.float64))
        mv = self.movers
        s = mv.s0[:, None] + mv.speed[:, None] * tau[None, :]
        x = road.x_at_arc(s)
        active = (x >= mv.x_lo[:, None]) & (x <= mv.x_hi[:, None])
        d = np.broadcast_to(mv.d[:, None], x.shape)
        yaw_offset = np.where(mv.speed < 0, np.pi, 0.0)[:, None]
        lift = (mv.raised * road.kerb_height)[:, None]
        kind, colour, seed = mv.kind, mv.colour, mv.seed
        if self.leads is not None and len(self.leads):
            ld = self.leads
            g = ld.gaps(tau)
            xl = road.x_at_arc(ld.drive.arc_at(tau)[None, :] + np.nan_to_num(g, nan=0.0))
            x = np.concatenate([x, xl])
            active = np.concatenate([active, np.isfinite(g)])
            d = np.concatenate([d, np.full(xl.shape, ld.drive.spec.lane_offset)])
            yaw_offset = np.concatenate([yaw_offset, np.zeros((len(ld), 1))])
            lift = np.concatenate([lift, np.zeros((len(ld), 1))])
            kind = np.concatenate([kind, ld.kind])
            colour = np.concatenate([colour, ld.colour])
            seed = np.concatenate([seed, ld.seed])
        px, py = road.place(x, d)
        z = road.height(px) + lift
        yaw = road.heading(x) + yaw_offset
        return kind, colour, seed, px, py, z, yaw, active

    def moving_boxes(self, road: Road, tau: float) -> tuple[W.Boxes, np.ndarray, np.ndarray]:
        """Boxes of the road users at ``tau``, the (C,3,2) lights of the lit vehicles and their (C,) half
        lengths."""
        kind, colour, seed, px, py, z, yaw, active = self.states(road, [tau])
        boxes = W.BoxList()
        lights, half_length = [], []
        for k in np.flatnonzero(active[:, 0]):
            kd = int(kind[k])
            lit = LIGHT_HEIGHT[kd] > 0
            _add_body(boxes, kd, px[k, 0], py[k, 0], z[k, 0], yaw[k, 0], colour[k], int(seed[k]), float(lit))
            if lit:
                fwd = np.array([np.cos(yaw[k, 0]), np.sin(yaw[k, 0]), 0.0])
                pos = np.array([px[k, 0], py[k, 0], z[k, 0] + LIGHT_HEIGHT[kd]]) + HALF_LENGTH[kd] * fwd
                lights.append(np.stack([pos, fwd], axis=1))
                half_length.append(HALF_LENGTH[kd])
        return boxes.build(), np.asarray(lights, np.float64).reshape(-1, 3, 2), np.asarray(half_length, np.float64)

    def moving_parts(self, road: Road, taus: np.ndarray, near: np.ndarray, reach: float):
        """Per part of every road user, its box at per-ray times ``taus`` (N,) (module World.moving_parts)."""
        unique, inverse = np.unique(taus, return_inverse=True)
        kind, colour, _, px, py, z, yaw, active = self.states(road, unique)
        dist = np.hypot(px - near[0], py - near[1])
        for k in np.flatnonzero((active & (dist < reach + HALF_LENGTH.max())).any(1)):
            c, s = np.cos(yaw[k]), np.sin(yaw[k])
            for (ox, oy, oz), half, material in PARTS[int(kind[k])]:
                centre = np.stack([px[k] + c * ox - s * oy, py[k] + s * ox + c * oy, z[k] + oz], -1)
                centre[~active[k]] = (0.0, 0.0, -1e4)  # not there at that time
                yield centre[inverse], yaw[k][inverse], np.asarray(half), material, colour[k]


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _add_body(boxes: W.BoxList, kind: int, px, py, z, yaw, colour, seed: int, emissive: float) -> None:
    c, s = np.cos(yaw), np.sin(yaw)
    for (ox, oy, oz), half, material in PARTS[kind]:
        centre = (px + c * ox - s * oy, py + s * ox + c * oy, z + oz)
        boxes.add(centre, float(yaw), half, material, colour, seed=seed, emissive=emissive)


def _vehicle_kinds(cfg: TrafficConfig, rng, n: int, buses: bool) -> np.ndarray:
    u = rng.uniform(size=n)
    kinds = np.where(u < cfg.van_share, VAN, CAR)
    if buses:
        kinds = np.where(u > 1 - cfg.bus_share, BUS, kinds)
    return kinds


def _colours(rng, kinds: np.ndarray) -> np.ndarray:
    car = CAR_PALETTE[rng.integers(len(CAR_PALETTE), size=len(kinds))]
    bus = BUS_PALETTE[rng.integers(len(BUS_PALETTE), size=len(kinds))]
    person = CLOTHES_PALETTE[rng.integers(len(CLOTHES_PALETTE), size=len(kinds))]
    out = np.where((kinds == BUS)[:, None], bus, car)
    return np.where((kinds >= CYCLIST)[:, None], person, out).astype(np.float32)


def parked_vehicles(cfg: TrafficConfig, street: W.Street, rng) -> W.Boxes:
    """Each parking slot occupied with its probability, by a car or a van, slightly askew."""
    slots = street.parking
    taken = rng.uniform(size=len(slots)) < slots.probability
    kinds = _vehicle_kinds(cfg, rng, len(slots), buses=False)
    colours = _colours(rng, kinds)
    skew = rng.normal(0, 0.03, len(slots))
    seeds = rng.integers(1 << 30, size=len(slots))
    boxes = W.BoxList()
    for i in np.flatnonzero(taken):
        x, y, z = slots.position[i]
        _add_body(boxes, int(kinds[i]), x, y, z, slots.yaw[i] + skew[i], colours[i], int(seeds[i]), 0.0)
    return boxes.build()


def _lane_users(rng, density_per_km: float, speed_range, direction: int, d: float, x_lo: float, x_hi: float,
                road: Road, tau_range: tuple[float, float], kinds_of, raised: bool = False) -> Movers:
    """Users of one lane (span ``[x_lo, x_hi]``) populated so the span holds ``density`` per km at every
    ``tau`` of ``tau_range``."""
    a_lo, a_hi = float(road.arc(x_lo)), float(road.arc(x_hi))
    v_max = speed_range[1]
    lo = a_lo - v_max * max(abs(tau_range[0]), abs(tau_range[1]))
    hi = a_hi + v_max * max(abs(tau_range[0]), abs(tau_range[1]))
    n = rng.poisson(density_per_km * (hi - lo) / 1000.0)
    kinds = kinds_of(n)
    return Movers(
        kind=kinds,
        s0=rng.uniform(lo, hi, n),
        speed=direction * rng.uniform(*speed_range, n),
        d=np.full(n, d),
        x_lo=np.full(n, x_lo),
        x_hi=np.full(n, x_hi),
        raised=np.full(n, raised),
        colour=_colours(rng, kinds),
        seed=rng.integers(1 << 30, size=n),
    )


def _runs(sections, keep) -> list[tuple[float, float]]:
    """Spans of consecutive sections for which ``keep(section)`` holds."""
    spans: list[list[float]] = []
    for s in sections:
        if not keep(s):
            continue
        if spans and spans[-1][1] == s.x0:
            spans[-1][1] = s.x1
        else:
            spans.append([s.x0, s.x1])
    return [(a, b) for a, b in spans]


def moving_road_users(cfg: TrafficConfig, street: W.Street, rng, side: int, tau_range) -> Movers:
    """Vehicles in every lane, cyclists and pedestrians (module docstring); ``side`` +1: left-hand traffic."""
    road = street.road
    lane = road.lane_width
    lo, hi = float(road.section_x[0]), float(road.section_x[-1])
    vehicles = lambda n: _vehicle_kinds(cfg, rng, n, buses=True)  # noqa: E731
    cyclists = lambda n: np.full(n, CYCLIST)  # noqa: E731
    walkers = lambda n: np.full(n, PEDESTRIAN)  # noqa: E731
    groups = [_lane_users(rng, cfg.oncoming_per_km, cfg.moving_speed_mps, -1, -side * lane / 2, lo, hi, road,
                          tau_range, vehicles)]
    for a, b in _runs(street.sections, lambda s: s.street.lanes_per_direction == 2):
        for direction in (1, -1):
            groups.append(_lane_users(rng, cfg.outer_lane_per_km, cfg.moving_speed_mps, direction,
                                      direction * side * 1.5 * lane, a, b, road, tau_range, vehicles))
    for s in street.sections:
        if s.street.parking_m == 0:
            for direction in (1, -1):
                groups.append(_lane_users(rng, cfg.cyclists_per_km, (3.5, 6.5), direction,
                                          direction * side * (s.half_width - 0.4), s.x0, s.x1, road, tau_range,
                                          cyclists))
        for col, pav_side in ((0, -1), (1, 1)):
            d = pav_side * (s.half_width + s.pavement[col] * rng.uniform(0.3, 0.75))
            for direction in (1, -1):
                groups.append(_lane_users(rng, cfg.pedestrians_per_km / 2, (0.9, 1.7), direction, d, s.x0, s.x1,
                                          road, tau_range, walkers, raised=True))
    return Movers.concat(groups)


def lead_episodes(cfg: TrafficConfig, rng, drive: Drive) -> Leads:
    """Episodes of a vehicle ahead over the drive's time span (the first may start before it)."""
    spec = drive.spec
    rows = []
    t = spec.tau_start - rng.uniform(0, sum(cfg.lead_hold_s) + sum(cfg.lead_free_s))
    while t < spec.tau_end:
        gap = rng.uniform(*cfg.lead_gap_m)
        ramp = 1.5 * (cfg.lead_far_m - gap) / cfg.lead_closing_mps  # smoothstep: peak rate = closing speed
        hold = rng.uniform(*cfg.lead_hold_s)
        rows.append((t, t + ramp, t + ramp + hold, t + 2 * ramp + hold, gap))
        t += 2 * ramp + hold + rng.uniform(*cfg.lead_free_s)
    rows_a = np.asarray(rows, np.float64).reshape(-1, 5)
    n = len(rows_a)
    kinds = _vehicle_kinds(cfg, rng, n, buses=True)
    return Leads(
        kind=kinds,
        colour=_colours(rng, kinds),
        seed=rng.integers(1 << 30, size=n),
        tau_start=rows_a[:, 0],
        hold_start=rows_a[:, 1],
        hold_end=rows_a[:, 2],
        tau_end=rows_a[:, 3],
        gap=rows_a[:, 4],
        wobble=rng.uniform(0, cfg.lead_gap_wobble, n),
        wobble_period=rng.uniform(15.0, 40.0, n),
        wobble_phase=rng.uniform(0, 2 * np.pi, n),
        far=cfg.lead_far_m,
        drive=drive,
    )


def build_traffic(cfg: TrafficConfig, street: W.Street, seed: int, drive: Drive, side: int) -> Traffic:
    """All road users of one traversal (``drive``) of ``street``; ``side`` +1: left-hand traffic."""
    rng = np.random.default_rng(seed)
    tau_range = (drive.spec.tau_start, drive.spec.tau_end)
    parked = parked_vehicles(cfg, street, rng)
    movers = moving_road_users(cfg, street, rng, side, tau_range)
    return Traffic(parked, movers, lead_episodes(cfg, rng, drive))


def vehicle_ahead_m(world: W.World, drive: Drive, taus) -> np.ndarray:
    """Distance (m) from the ego to the nearest vehicle ahead in its lane at each of ``taus`` (inf: none):
    along-road distance to any vehicle within ``AHEAD_LANE_HALF_M`` of the ego's lane centre, moving the
    ego's way, in front of the ego."""
    road = world.road
    tau = np.atleast_1d(np.asarray(taus, np.float64))
    kind, _, _, px, py, _, yaw, active = world.traffic.states(road, tau)
    xs, ds = road.local(px, py)
    ego_arc = drive.arc_at(tau)[None, :]
    ahead = road.arc(xs) - ego_arc
    heading = road.heading(xs)
    same_way = np.cos(yaw - heading) > 0
    in_lane = np.abs(ds - drive.spec.lane_offset) < AHEAD_LANE_HALF_M
    vehicle = (kind <= BUS)[:, None]
    ok = active & vehicle & same_way & in_lane & (ahead > 0)
    return np.where(ok, ahead, np.inf).min(0) if len(kind) else np.full(len(tau), np.inf)
