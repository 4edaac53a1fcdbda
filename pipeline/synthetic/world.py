"""The procedural driving world: a gently curving street lined with buildings, parked and moving
cars, street lamps and trees.

Frames: the world frame is metric with ``z`` up.  The road centre line is ``y = c(x)`` (a sum of two
long sinusoids, so turns are gentle); ``d`` is the signed lateral offset from it (positive = left of
the direction of increasing ``x``).  Cross-section: asphalt for ``|d| < road_half_width`` at ``z=0``;
beyond it a kerb of ``kerb_height`` and a pavement/verge at that height, on which buildings stand.

Every object is an analytic primitive (yaw-oriented box or sphere), so depth is exact.  Moving cars
are a function of the *scene time* ``tau`` only, so two drives that pass the same place at the same
``tau`` with the same poses see identical geometry (how paired day/night test frames are made).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import WorldConfig

# Material ids (see shading.py for their appearance).
ASPHALT, PAVEMENT, KERB, FACADE, CAR_BODY, CAR_GLASS, TYRE, POLE, LAMP, TRUNK, FOLIAGE = range(11)

# Car geometry in the car frame (x forward, y left, z up, origin on the ground at the car centre):
# (centre, half size, material) of body, cabin and wheel band.  A mid-size hatchback.
_CAR_PARTS = (
    ((0.0, 0.0, 0.70), (2.15, 0.88, 0.32), CAR_BODY),
    ((-0.25, 0.0, 1.25), (1.15, 0.78, 0.23), CAR_GLASS),
    ((0.0, 0.0, 0.22), (1.85, 0.84, 0.20), TYRE),
)
CAR_HALF_LENGTH = 2.15


@dataclass(frozen=True)
class Boxes:
    """Yaw-oriented boxes.  ``centre`` (M,3), ``yaw`` (M,), ``half`` (M,3), ``material`` (M,),
    ``colour`` (M,3) base albedo, ``params`` (M,4) material parameters, ``seed`` (M,) texture seed,
    ``emissive`` (M,) 1 for objects that carry lights at night (moving cars, lamp heads)."""

    centre: np.ndarray
    yaw: np.ndarray
    half: np.ndarray
    material: np.ndarray
    colour: np.ndarray
    params: np.ndarray
    seed: np.ndarray
    emissive: np.ndarray

    def __len__(self) -> int:
        return len(self.yaw)

    @staticmethod
    def concat(parts: list["Boxes"]) -> "Boxes":
        return Boxes(*(np.concatenate([getattr(p, f) for p in parts]) for f in Boxes.__dataclass_fields__))

    def mirrored(self, z0: float = 0.0) -> "Boxes":
        """The scene reflected in the horizontal plane ``z = z0`` (used for wet-road reflections)."""
        c = self.centre.copy()
        c[:, 2] = 2 * z0 - c[:, 2]
        return Boxes(c, self.yaw, self.half, self.material, self.colour, self.params, self.seed, self.emissive)


@dataclass(frozen=True)
class Spheres:
    centre: np.ndarray  # (K,3)
    radius: np.ndarray  # (K,)
    material: np.ndarray
    colour: np.ndarray
    seed: np.ndarray

    def __len__(self) -> int:
        return len(self.radius)

    def mirrored(self, z0: float = 0.0) -> "Spheres":
        c = self.centre.copy()
        c[:, 2] = 2 * z0 - c[:, 2]
        return Spheres(c, self.radius, self.material, self.colour, self.seed)


@dataclass(frozen=True)
class Scene:
    """The world's geometry at one scene time: what the ray caster sees."""

    road: "Road"
    boxes: Boxes
    spheres: Spheres
    lamps: np.ndarray  # (L,3) street-lamp light positions
    headlights: np.ndarray  # (C,3,2) moving-car head/tail light positions and their forward axis


@dataclass(frozen=True)
class Road:
    amplitude: tuple[float, float]
    wavelength: tuple[float, float]
    phase: tuple[float, float]
    half_width: float
    pavement_width: float
    kerb_height: float

    def centre_y(self, x):
        x = np.asarray(x, dtype=np.float64)
        return sum(a * np.sin(2 * np.pi * x / w + p) for a, w, p in zip(self.amplitude, self.wavelength, self.phase))

    def slope(self, x):
        x = np.asarray(x, dtype=np.float64)
        return sum(
            a * 2 * np.pi / w * np.cos(2 * np.pi * x / w + p)
            for a, w, p in zip(self.amplitude, self.wavelength, self.phase)
        )

    def heading(self, x):
        return np.arctan(self.slope(x))

    def lateral_offset(self, x, y):
        """Signed distance of ground points from the centre line (left positive), first order."""
        return (y - self.centre_y(x)) * np.cos(self.heading(x))

    def place(self, x, d):
        """World (x, y) of the point at centre-line abscissa ``x`` and lateral offset ``d``."""
        th = self.heading(x)
        return x - d * np.sin(th), self.centre_y(x) + d * np.cos(th)


@dataclass(frozen=True)
class MovingCars:
    """Oncoming traffic: car k is at centre-line abscissa ``x0[k] - speed[k] * tau`` in lane ``d[k]``."""

    x0: np.ndarray
    d: np.ndarray
    speed: np.ndarray
    colour: np.ndarray
    seed: np.ndarray


@dataclass(frozen=True)
class World:
    road: Road
    static_boxes: Boxes
    spheres: Spheres
    lamps: np.ndarray
    moving: MovingCars
    seed: int

    def static_scene(self) -> Scene:
        """Everything but the moving cars (for casting rays taken at many different times)."""
        return Scene(self.road, self.static_boxes, self.spheres, self.lamps, np.zeros((0, 3, 2)))

    def moving_car_parts(self, taus: np.ndarray):
        """Per moving car and part, boxes at per-ray times ``taus`` (N,): yields
        ``(car, centre (N,3), yaw (N,), half (3,), material, colour)``."""
        road, mv = self.road, self.moving
        for k in range(len(mv.x0)):
            x = mv.x0[k] - mv.speed[k] * taus
            px, py = road.place(x, mv.d[k])
            yaw = road.heading(x) + np.pi  # oncoming
            c, s = np.cos(yaw), np.sin(yaw)
            for (ox, oy, oz), half, material in _CAR_PARTS:
                centre = np.stack([px + c * ox - s * oy, py + s * ox + c * oy, np.full_like(px, oz)], -1)
                yield k, centre, yaw, np.asarray(half), material, mv.colour[k]

    def scene_at(self, tau: float) -> Scene:
        boxes, lights = _moving_car_boxes(self.road, self.moving, tau)
        return Scene(self.road, Boxes.concat([self.static_boxes, boxes]), self.spheres, self.lamps, lights)


def _empty_boxes() -> Boxes:
    return Boxes(
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros(0, np.int32),
        np.zeros((0, 3), np.float32),
        np.zeros((0, 4), np.float32),
        np.zeros(0, np.int64),
        np.zeros(0, np.float32),
    )


class _BoxList:
    def __init__(self):
        self.rows: list[tuple] = []

    def add(self, centre, yaw, half, material, colour, params=(0, 0, 0, 0), seed=0, emissive=0.0):
        self.rows.append((centre, yaw, half, material, colour, params, seed, emissive))

    def build(self) -> Boxes:
        if not self.rows:
            return _empty_boxes()
        cols = list(zip(*self.rows))
        return Boxes(
            np.asarray(cols[0], np.float64),
            np.asarray(cols[1], np.float64),
            np.asarray(cols[2], np.float64),
            np.asarray(cols[3], np.int32),
            np.asarray(cols[4], np.float32),
            np.asarray(cols[5], np.float32),
            np.asarray(cols[6], np.int64),
            np.asarray(cols[7], np.float32),
        )


def _add_car(
    boxes: _BoxList, road: Road, x: float, d: float, yaw_offset: float, colour, seed: int, emissive: float = 0.0
) -> None:
    px, py = road.place(x, d)
    yaw = float(road.heading(x)) + yaw_offset
    c, s = np.cos(yaw), np.sin(yaw)
    for (ox, oy, oz), half, material in _CAR_PARTS:
        centre = (px + c * ox - s * oy, py + s * ox + c * oy, oz)
        boxes.add(centre, yaw, half, material, colour, seed=seed, emissive=emissive)


_FACADE_PALETTE = np.array(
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
_CAR_PALETTE = np.array(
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


def build_world(cfg: WorldConfig, seed: int, x_range: tuple[float, float]) -> World:
    """Lay out a street along ``x`` in ``x_range`` (metres) from one seed, deterministically."""
    rng = np.random.default_rng(seed)
    road = Road(
        amplitude=(cfg.curve_amplitude_m, 0.35 * cfg.curve_amplitude_m),
        wavelength=(cfg.curve_wavelength_m, 0.41 * cfg.curve_wavelength_m),
        phase=tuple(float(p) for p in rng.uniform(0, 2 * np.pi, 2)),
        half_width=cfg.road_half_width_m,
        pavement_width=cfg.pavement_width_m,
        kerb_height=cfg.kerb_height_m,
    )
    x0, x1 = x_range[0] - cfg.margin_m, x_range[1] + cfg.margin_m
    boxes = _BoxList()
    spheres: list[tuple] = []
    lamps: list[tuple] = []
    edge = cfg.road_half_width_m + cfg.pavement_width_m
    for side in (-1.0, 1.0):
        # Buildings: a row of blocks with random widths, gaps, setbacks and heights.
        x = x0 + rng.uniform(0, 10)
        while x < x1:
            width = rng.uniform(*cfg.building_width_m)
            depth = rng.uniform(*cfg.building_depth_m)
            height = rng.uniform(*cfg.building_height_m)
            setback = rng.uniform(*cfg.building_setback_m)
            xc = x + width / 2
            d = side * (edge + setback + depth / 2)
            px, py = road.place(xc, d)
            colour = _FACADE_PALETTE[rng.integers(len(_FACADE_PALETTE))] * rng.uniform(0.85, 1.1)
            floor_h, window_w = rng.uniform(2.9, 3.6), rng.uniform(2.2, 3.8)
            boxes.add(
                (px, py, cfg.kerb_height_m + height / 2),
                float(road.heading(xc)),
                (width / 2, depth / 2, height / 2),
                FACADE,
                np.clip(colour, 0, 1),
                params=(floor_h, window_w, rng.uniform(0.25, 0.45), rng.uniform()),
                seed=int(rng.integers(1 << 30)),
            )
            x += width + rng.uniform(*cfg.building_gap_m)
        # Parked cars in the parking strip next to the kerb.
        x = x0 + rng.uniform(0, 8)
        while x < x1:
            if rng.uniform() < cfg.parked_car_probability:
                _add_car(
                    boxes,
                    road,
                    x,
                    side * (cfg.road_half_width_m - 1.05),
                    rng.normal(0, 0.03),
                    _CAR_PALETTE[rng.integers(len(_CAR_PALETTE))],
                    int(rng.integers(1 << 30)),
                )
            x += 2 * CAR_HALF_LENGTH + rng.uniform(0.8, 4.0)
        # Street lamps (pole, arm over the road, head) and trees between them, on the pavement.
        x = x0 + rng.uniform(0, cfg.lamp_spacing_m)
        while x < x1:
            d_pole = side * (cfg.road_half_width_m + 0.5)
            px, py = road.place(x, d_pole)
            yaw = float(road.heading(x))
            boxes.add((px, py, cfg.kerb_height_m + 3.0), yaw, (0.09, 0.09, 3.0), POLE, (0.25, 0.26, 0.28))
            hx, hy = road.place(x, d_pole - side * 0.9)
            boxes.add((hx, hy, cfg.kerb_height_m + 5.95), yaw, (0.12, 0.9, 0.05), POLE, (0.25, 0.26, 0.28))
            lx, ly = road.place(x, d_pole - side * 1.5)
            boxes.add((lx, ly, cfg.kerb_height_m + 5.85), yaw, (0.3, 0.16, 0.07), LAMP, (0.85, 0.85, 0.8), emissive=1.0)
            lamps.append((lx, ly, cfg.kerb_height_m + 5.7))
            for k in range(cfg.trees_per_lamp_gap):
                if rng.uniform() < 0.75:
                    xt = x + cfg.lamp_spacing_m * (k + 1) / (cfg.trees_per_lamp_gap + 1) + rng.normal(0, 1.0)
                    tx, ty = road.place(xt, side * (cfg.road_half_width_m + cfg.pavement_width_m * 0.6))
                    trunk_h = rng.uniform(2.2, 3.2)
                    boxes.add(
                        (tx, ty, cfg.kerb_height_m + trunk_h / 2),
                        rng.uniform(0, np.pi),
                        (0.14, 0.14, trunk_h / 2),
                        TRUNK,
                        (0.35, 0.24, 0.15),
                        seed=int(rng.integers(1 << 30)),
                    )
                    r = rng.uniform(1.3, 2.2)
                    spheres.append(
                        (
                            (tx, ty, cfg.kerb_height_m + trunk_h + 0.7 * r),
                            r,
                            np.array([0.18, 0.38, 0.12]) * rng.uniform(0.8, 1.2),
                            int(rng.integers(1 << 30)),
                        )
                    )
            x += cfg.lamp_spacing_m * rng.uniform(0.85, 1.15)
    # Oncoming traffic, spread over the route and beyond so the lane is populated at every tau.
    n_moving = int(cfg.moving_cars_per_km * (x1 - x0 + 2 * cfg.moving_span_m) / 1000.0)
    moving = MovingCars(
        x0=np.sort(rng.uniform(x0, x1 + 2 * cfg.moving_span_m, n_moving)),
        d=np.full(n_moving, cfg.oncoming_lane_offset_m),
        speed=rng.uniform(*cfg.moving_speed_mps, n_moving),
        colour=_CAR_PALETTE[rng.integers(len(_CAR_PALETTE), size=n_moving)],
        seed=rng.integers(1 << 30, size=n_moving),
    )
    sph = Spheres(
        np.asarray([s[0] for s in spheres], np.float64).reshape(-1, 3),
        np.asarray([s[1] for s in spheres], np.float64),
        np.full(len(spheres), FOLIAGE, np.int32),
        np.asarray([s[2] for s in spheres], np.float32).reshape(-1, 3),
        np.asarray([s[3] for s in spheres], np.int64),
    )
    return World(road, boxes.build(), sph, np.asarray(lamps, np.float64).reshape(-1, 3), moving, seed)


def _moving_car_boxes(road: Road, moving: MovingCars, tau: float) -> tuple[Boxes, np.ndarray]:
    """Boxes of the oncoming cars at scene time ``tau`` plus their light positions."""
    boxes = _BoxList()
    lights = []
    xs = moving.x0 - moving.speed * tau
    for k in range(len(xs)):
        # Oncoming: they drive towards -x, so the car frame is turned by pi.
        _add_car(
            boxes, road, float(xs[k]), float(moving.d[k]), np.pi, moving.colour[k], int(moving.seed[k]), emissive=1.0
        )
        yaw = float(road.heading(xs[k])) + np.pi
        fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        px, py = road.place(float(xs[k]), float(moving.d[k]))
        lights.append((np.array([px, py, 0.75]) + CAR_HALF_LENGTH * fwd, fwd))
    arr = np.asarray([np.stack(li, axis=1) for li in lights]).reshape(-1, 3, 2)
    return boxes.build(), arr
