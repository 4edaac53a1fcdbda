"""The synthetic world's geometry (pipeline/synthetic/road, layout, street, traffic, trajectory): known answers
on hand-made roads, and properties of laid-out streets and planned drives (no rendering)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.config import load_params
from pipeline.data.nuscenes.conditions import condition_from_description
from pipeline.geometry.transforms import euler_to_matrix
from pipeline.synthetic import world as W
from pipeline.synthetic.raytrace import GROUND, _new_hits, intersect_ground
from pipeline.synthetic.road import ASPHALT, KERB, PAVEMENT, Junctions, Road, first_height_crossing
from pipeline.synthetic.street import build_street
from pipeline.synthetic.traffic import Leads, vehicle_ahead_m
from pipeline.synthetic.trajectory import Drive, DriveSpec, rotation_zyx
from tests.conftest import PARAMS

CFG = load_params(PARAMS).synth


def _road(height_x=(0.0,), height_coef=((0.0, 0.0, 0.0),), heading_x=(-500.0, 500.0), heading=(0.0, 0.0),
          half_width=5.0, pavement=3.0, junctions=None) -> Road:
    """A hand-made road: one section over [-500, 500], the given height pieces and heading knots."""
    jn = junctions or Junctions(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 2), bool), np.zeros(0))
    return Road(
        heading_knot_x=np.asarray(heading_x, float), heading_knot=np.asarray(heading, float),
        height_x=np.asarray(height_x, float), height_coef=np.asarray(height_coef, float),
        section_x=np.array([-500.0, 500.0]), section_fill=np.array([[W.GRASS, W.GRASS]]),
        section_lanes=np.array([1]), width_x=np.array([-500.0, 500.0]),
        half_width_at_knots=np.full(2, half_width), pavement_at_knots=np.full((2, 2), pavement),
        junctions=jn, kerb_height=0.14, lane_width=3.5)


def _scene(road: Road) -> W.Scene:
    return W.Scene(road, W.empty_boxes(), W.Spheres(np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int32),
                                                    np.zeros((0, 3), np.float32), np.zeros(0, np.int64)),
                   np.zeros((0, 3)), np.zeros((0, 3, 2)))


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def test_rays_meet_a_4_percent_grade_exactly():
    """Ground z = 0.04 x.  A ray from 1.5 m above it at x = 30 descending 0.05 per metre lands s metres on
    where 1.5 - 0.05 s = 0.04 s, s = 1.5 / 0.09; one climbing 0.02 per metre (it would never meet flat ground)
    lands at s = 1.5 / 0.02."""
    road = _road(height_coef=((0.0, 0.04, 0.0),))
    origin = np.array([30.0, 0.0, 1.2 + 1.5])
    dirs = np.stack([_unit([1, 0, -0.05]), _unit([1, 0, 0.02]), _unit([1, 0, 0.05])])
    t = first_height_crossing(road, origin, dirs, 0.0, 400.0)
    expected = np.array([1.5 / 0.09 * np.linalg.norm([1, 0, -0.05]), 1.5 / 0.02 * np.linalg.norm([1, 0, 0.02])])
    assert t[:2] == pytest.approx(expected, rel=1e-12)
    assert t[2] == np.inf  # climbs faster than the road
    # through the ray caster: carriageway at h, pavement at h + kerb beyond |y| = 5 (10 m on: z = 1.6 + 0.14)
    hits = _new_hits((2,))
    pav = _unit([10.0, 6.0, 0.4 + 0.14 - 1.5])
    intersect_ground(_scene(road), origin, np.stack([dirs[0], pav]).astype(np.float32), hits)
    assert hits.kind.tolist() == [GROUND, GROUND] and hits.index.tolist() == [ASPHALT, PAVEMENT]
    assert hits.t == pytest.approx([expected[0], np.linalg.norm([10.0, 6.0, 0.54 - 1.5])], rel=1e-6)


def test_rays_meet_a_vertical_curve_exactly():
    """A parabolic crest piece h = 1e-3 u^2 from x = 0: the horizontal ray at z = 2 meets it at x = sqrt(2000)."""
    road = _road(height_x=(-100.0, 0.0, 300.0), height_coef=((0.0, 0.0, 0.0), (0.0, 0.0, 1e-3), (90.0, 0.6, 0.0)))
    t = first_height_crossing(road, np.array([-50.0, 0.0, 2.0]), np.array([[1.0, 0.0, 0.0]]), 0.0, 400.0)
    assert t[0] == pytest.approx(50.0 + np.sqrt(2000.0), rel=1e-12)
    assert road.height(300.0) == pytest.approx(90.0) and road.grade(299.999) == pytest.approx(0.6, abs=1e-5)


def test_a_ray_below_the_kerb_top_hits_the_kerb_face():
    """From (0, 0, 1) towards (0, 5, 0.07): it is between road and kerb top where |d| = 5, the kerb line."""
    hits = _new_hits((1,))
    direction = _unit([0.0, 5.0, 0.07 - 1.0])
    intersect_ground(_scene(_road()), np.array([0.0, 0.0, 1.0]), direction[None].astype(np.float32), hits)
    assert hits.index[0] == KERB
    assert hits.t[0] == pytest.approx(np.linalg.norm([0.0, 5.0, -0.93]), abs=1e-3)


def test_centre_line_closed_form_and_its_inverse_on_a_turn():
    """Heading straight, then a 0.6 rad turn over 60 m: c(x) is the integral of tan(heading); local() inverts
    place() to 0.1 mm at offsets up to 30 m (Newton across the kinks of the curvature)."""
    road = _road(heading_x=(-500.0, 100.0, 160.0, 500.0), heading=(0.0, 0.0, 0.6, 0.6))
    xs = np.linspace(100.0, 160.0, 60001)
    numeric = np.concatenate([[0.0], np.cumsum(0.5 * (np.tan(road.heading(xs[1:])) + np.tan(road.heading(xs[:-1])))
                                               * np.diff(xs))])
    assert road.centre_y(xs) == pytest.approx(numeric, abs=1e-6)
    assert road.centre_y(300.0) == pytest.approx(road.centre_y(160.0) + np.tan(0.6) * 140.0)
    x = np.random.default_rng(0).uniform(50, 250, 500)
    d = np.random.default_rng(1).uniform(-30, 30, 500)
    xb, db = road.local(*road.place(x, d))
    assert np.abs(xb - x).max() < 1e-4 and np.abs(db - d).max() < 1e-4


def test_ego_rotation_is_the_zyx_euler_rotation():
    angles = np.random.default_rng(2).uniform(-0.5, 0.5, (5, 3))
    got = rotation_zyx(angles[:, 0], angles[:, 1], angles[:, 2])
    assert np.allclose(got, [euler_to_matrix(*a) for a in angles], atol=1e-12)


@pytest.fixture(scope="module")
def street() -> W.Street:
    return build_street(CFG.world, 7, (0.0, 1500.0))


def _facade_corners_local(street: W.Street):
    b = street.boxes
    fac = np.flatnonzero(b.material == W.FACADE)
    c, s = np.cos(b.yaw[fac])[:, None], np.sin(b.yaw[fac])[:, None]
    sx = np.array([-1, -1, 1, 1])[None] * b.half[fac, :1]
    sy = np.array([-1, 1, -1, 1])[None] * b.half[fac, 1:2]
    px = b.centre[fac, :1] + c * sx - s * sy
    py = b.centre[fac, 1:2] + s * sx + c * sy
    return street.road.local(px, py)


def test_side_streets_leave_a_gap_in_the_building_rows(street):
    """No building of the main road's rows stands in a side street (along-road distance to the junction below
    its half-width + pavement); the ground there is carriageway, beside it pavement."""
    road = street.road
    jn = road.junctions
    x, d = _facade_corners_local(street)
    assert len(jn) >= 4
    for j in range(len(jn)):
        for col, side in ((0, -1), (1, 1)):
            if not jn.sides[j, col]:
                continue
            w = float(road.half_width(jn.x[j]))
            band = float(jn.half_width[j] + jn.pavement[j])
            near_road = (side * d.min(1) > w) & (side * d.max(1) < w + 15.0)  # main-road rows: within 15 m
            along = np.abs(road.arc(x) - road.arc(jn.x[j]))
            assert not (near_road[:, None] & (along < band - 0.01)).any(), (j, side)
            gx, gy = road.place(jn.x[j], side * (w + 3.0))
            raised, material = road.ground_at(gx, gy)
            assert not raised and material == ASPHALT
            beside = jn.x[j] + (band + 2.0) * np.cos(road.heading(jn.x[j]))
            bx, by = road.place(beside, side * (float(road.half_width(beside)) + 1.0))
            assert road.ground_at(bx, by)[0]


def test_street_types_change_along_a_route(street):
    kinds = [s.kind for s in street.sections]
    lengths = np.array([s.x1 - s.x0 for s in street.sections])
    assert len(set(kinds)) >= 4
    assert lengths.min() >= CFG.world.section_length_m[0] and lengths.max() <= CFG.world.section_length_m[1]
    assert len({s.half_width for s in street.sections}) >= 3  # narrow streets and boulevards
    grade = street.road.grade(np.linspace(0, 1500, 3001))
    assert np.abs(grade).max() <= CFG.world.max_grade + 1e-12 and np.abs(grade).max() > 0.02
    turn = np.abs(np.diff(street.road.heading_knot))
    assert turn.max() > np.radians(10)  # visible turns


def test_buildings_and_parked_cars_stand_on_the_local_ground(street):
    road = street.road
    b = street.boxes
    fac = np.flatnonzero(b.material == W.FACADE)
    bottom = b.centre[fac, 2] - b.half[fac, 2]
    assert (bottom < road.height(b.centre[fac, 0]) - 0.3).all()  # foundations below the ground at the centre
    slots = street.parking
    assert np.allclose(slots.position[:, 2], road.ground_z(slots.position[:, 0], slots.position[:, 1]), atol=1e-9)


def test_dead_lamps_give_no_light():
    world = dataclasses.replace(CFG.world, lamp_dead_probability=0.5)
    st = build_street(world, 3, (0.0, 800.0))
    heads = np.flatnonzero(st.boxes.material == W.LAMP)
    dist = np.linalg.norm(st.boxes.centre[heads, None, :2] - st.lamps[None, :, :2], axis=-1)
    lit = (dist < 0.05).sum(1)
    on = st.boxes.emissive[heads] > 0
    assert (lit[on] == 1).all() and (lit[~on] == 0).all()
    assert 0.3 < (~on).mean() < 0.7 and len(st.lamps) == on.sum()
    spacing = np.diff(np.sort(st.road.arc(st.road.local(st.boxes.centre[heads, 0], st.boxes.centre[heads, 1])[0])))
    assert spacing.std() > 1.0  # irregular


@pytest.fixture(scope="module")
def tiny_plan():
    from pipeline.synthetic.robotcar_writer import plan_robotcar

    return plan_robotcar(CFG, CFG.selected("tiny"), CFG.seed)


def test_robotcar_drives_on_the_left_and_traffic_comes_the_other_way(tiny_plan):
    road = tiny_plan.street.road
    for run in tiny_plan.runs:
        poses = tiny_plan.drive(run).ego_poses(run.tau(run.frame_us))
        _, d = road.local(poses[:, 0, 3], poses[:, 1, 3])
        assert (d > 1.0).all() and (d < 2.5).all()
        mv = tiny_plan.world_of(run).traffic.movers
        oncoming = (mv.speed < 0) & (mv.kind <= 2)
        assert (mv.d[oncoming] < 0).all() and (mv.d[(mv.speed > 0) & (mv.kind <= 2)] > 0).all()


def test_nuscenes_traffic_side_follows_the_location():
    from pipeline.synthetic.nuscenes_writer import plan_nuscenes

    plan = plan_nuscenes(CFG, CFG.selected("default"), CFG.seed)
    sides = set()
    for e in plan.scenes:
        poses = plan.drive(e).ego_poses(np.linspace(0, 1, 5))
        _, d = plan.world_of(e).road.local(poses[:, 0, 3], poses[:, 1, 3])
        left = e.spec.location.startswith("singapore")
        assert (np.sign(d) == (1 if left else -1)).all(), e.spec.location
        sides.add(left)
    assert sides == {True, False}
    rainy = [e for e in plan.scenes if e.render_condition == "night-rain"]
    assert rainy and all(condition_from_description(e.spec.description) == "night" and "rain" in
                         e.spec.description.lower() and e.spec.condition == "night" for e in rainy)


def test_day_and_night_share_the_street_not_the_cars(tiny_plan):
    day, night = (tiny_plan.world_of(r) for r in tiny_plan.runs)
    assert day.street is night.street and day.static_scene().lamps is night.static_scene().lamps
    assert len(day.traffic.parked) != len(night.traffic.parked) or not np.array_equal(
        day.traffic.parked.centre, night.traffic.parked.centre)
    assert not np.array_equal(day.traffic.movers.s0, night.traffic.movers.s0)


def _straight_drive(tau_end: float = 400.0) -> Drive:
    road = _road(heading_x=(-500.0, 10000.0), half_width=7.0)
    road = dataclasses.replace(road, section_x=np.array([-500.0, 10000.0]))
    spec = DriveSpec(0.0, -1.0, tau_end, 1.75, (10.0, 10.0), 9.0, 0.0, 0.0, 0.0, 0.0)
    return Drive(road, spec)


def test_the_vehicle_ahead_closes_in_keeps_pace_and_pulls_away():
    """One episode: joins 90 m ahead at tau 10, gap 15 m from tau 40 to 70 (no drift), gone at 100."""
    drive = _straight_drive()
    leads = Leads(np.array([0]), np.zeros((1, 3), np.float32), np.array([1]), np.array([10.0]), np.array([40.0]),
                  np.array([70.0]), np.array([100.0]), np.array([15.0]), np.array([0.0]), np.array([20.0]),
                  np.array([0.0]), 90.0, drive)
    from pipeline.synthetic.traffic import Movers, Traffic

    empty = Movers(*(np.zeros(0) for _ in range(9)))
    empty = dataclasses.replace(empty, kind=np.zeros(0, int), colour=np.zeros((0, 3)), raised=np.zeros(0, bool))
    world = W.World(W.Street(drive.road, W.empty_boxes(), _scene(drive.road).spheres, np.zeros((0, 3)),
                             W.ParkingSlots(np.zeros((0, 3)), np.zeros(0), np.zeros(0)), (), 0),
                    Traffic(W.empty_boxes(), empty, leads))
    taus = np.array([5.0, 10.0, 40.0, 55.0, 70.0, 100.0, 101.0])
    ahead = vehicle_ahead_m(world, drive, taus)
    assert ahead[[0, 6]].tolist() == [np.inf, np.inf]
    assert ahead[1:6] == pytest.approx([90.0, 15.0, 15.0, 15.0, 90.0], abs=1e-6)
    g = leads.gaps(np.arange(10.0, 100.0, 0.01))[0]
    assert np.abs(np.diff(g) / 0.01).max() == pytest.approx(1.5 * 75.0 / 30.0, rel=1e-3)  # smoothstep peak rate


def test_a_vehicle_is_ahead_in_30_to_50_percent_of_the_time():
    """With the params' episode lengths, over a long drive (the share is a design target of synth.traffic)."""
    from pipeline.synthetic.traffic import lead_episodes

    drive = _straight_drive(4000.0)
    leads = lead_episodes(CFG.world.traffic, np.random.default_rng(5), drive)
    g = leads.gaps(np.arange(0.0, 4000.0, 0.5))
    share = (np.nan_to_num(g, nan=np.inf) < 50.0).any(0).mean()
    assert 0.3 <= share <= 0.5, share
    hold = np.nan_to_num(g, nan=np.inf).min(0)
    assert (hold[np.isfinite(hold)] >= CFG.world.traffic.lead_gap_m[0] * (1 - CFG.world.traffic.lead_gap_wobble)).all()
