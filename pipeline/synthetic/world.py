"""The procedural driving world: a street (road, buildings, lamps, trees: :mod:`.street`) plus the road
users of one traversal of it (parked and moving vehicles, cyclists, pedestrians: :mod:`.traffic`).

Every object is an analytic primitive (yaw-oriented box or sphere) and the ground is the exact height
field of :mod:`.road`, so depth is exact.  Moving objects are functions of the drive's scene time
``tau``; the static street is shared by every traversal of it (the day and the night run of a route, the
scenes of one nuScenes street), while parked cars and traffic are drawn per traversal.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from pipeline.synthetic.road import ASPHALT, GRASS, KERB, PAVEMENT, Road

if TYPE_CHECKING:  # pragma: no cover
    from pipeline.synthetic.traffic import Traffic

# Material ids (see surfaces.py for their appearance).  Ground: ASPHALT, PAVEMENT, KERB, GRASS.
FACADE, CAR_BODY, CAR_GLASS, TYRE, POLE, LAMP, TRUNK, FOLIAGE = range(3, 11)
PERSON, BIKE = 12, 13
CAR_HALF_LENGTH = 2.15  # a car's half length (vans and buses are longer: Scene.vehicle_half_length)
__all__ = ["ASPHALT", "PAVEMENT", "KERB", "GRASS", "FACADE", "CAR_BODY", "CAR_GLASS", "TYRE", "POLE", "LAMP",
           "TRUNK", "FOLIAGE", "PERSON", "BIKE", "CAR_HALF_LENGTH", "Boxes", "Spheres", "Scene", "Street", "World",
           "Road"]


@dataclass(frozen=True)
class Boxes:
    """Yaw-oriented boxes.  ``centre`` (M,3), ``yaw`` (M,), ``half`` (M,3), ``material`` (M,),
    ``colour`` (M,3) base albedo, ``params`` (M,4) material parameters, ``seed`` (M,) texture seed,
    ``emissive`` (M,) 1 for objects that carry lights at night (moving vehicles, working lamp heads)."""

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
        """The boxes reflected in the horizontal plane ``z = z0`` (used for wet-road reflections)."""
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

    road: Road
    boxes: Boxes
    spheres: Spheres
    lamps: np.ndarray  # (L,3) light positions of the WORKING street lamps
    headlights: np.ndarray  # (C,3,2) per lit vehicle: column 0 front-centre light position, 1 forward unit axis
    vehicle_half_length: np.ndarray | None = None  # (C,) half length of each lit vehicle (rear = front - 2 hl axis)


def empty_boxes() -> Boxes:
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


class BoxList:
    """Accumulates boxes row by row; :meth:`build` makes the arrays."""

    def __init__(self):
        self.rows: list[tuple] = []

    def add(self, centre, yaw, half, material, colour, params=(0, 0, 0, 0), seed=0, emissive=0.0):
        self.rows.append((centre, yaw, half, material, colour, params, seed, emissive))

    def build(self) -> Boxes:
        if not self.rows:
            return empty_boxes()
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


@dataclass(frozen=True, eq=False)
class ParkingSlots:
    """Where a vehicle may be parked: world position on the ground ``(M,3)``, ``yaw`` (M,), and the
    occupancy probability of each slot (the street type's)."""

    position: np.ndarray
    yaw: np.ndarray
    probability: np.ndarray

    def __len__(self) -> int:
        return len(self.yaw)


@dataclass(frozen=True, eq=False)
class Street:
    """The static street, shared by every traversal: road, boxes, foliage spheres, working lamps,
    parking slots and the sections it was laid out from (:class:`pipeline.synthetic.layout.Section`)."""

    road: Road
    boxes: Boxes
    spheres: Spheres
    lamps: np.ndarray
    parking: ParkingSlots
    sections: tuple
    seed: int


@dataclass(frozen=True, eq=False)
class World:
    """One traversal's world: the street plus its road users."""

    street: Street
    traffic: "Traffic"

    @property
    def road(self) -> Road:
        return self.street.road

    @property
    def seed(self) -> int:
        return self.street.seed

    @cached_property
    def _static_boxes(self) -> Boxes:
        return Boxes.concat([self.street.boxes, self.traffic.parked])

    def static_scene(self) -> Scene:
        """Everything but the moving road users (for casting rays taken at many different times)."""
        s = self.street
        return Scene(s.road, self._static_boxes, s.spheres, s.lamps, np.zeros((0, 3, 2)), np.zeros(0))

    def scene_at(self, tau: float) -> Scene:
        boxes, lights, half_length = self.traffic.moving_boxes(self.road, tau)
        s = self.street
        return Scene(s.road, Boxes.concat([self._static_boxes, boxes]), s.spheres, s.lamps, lights, half_length)

    def moving_parts(self, taus: np.ndarray, near: np.ndarray, reach: float):
        """Per moving part, boxes at per-ray times ``taus`` (N,): yields ``(centre (N,3), yaw (N,),
        half (3,), material, colour)``; road users never within ``reach`` of the point ``near`` are skipped."""
        yield from self.traffic.moving_parts(self.road, taus, near, reach)
