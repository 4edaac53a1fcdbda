"""Known answers of the renderer's physics on small hand-built scenes (no street, no writers): shadow rays of
lamps and of the sun, auto-exposure, motion blur along the exact flow, wet-road mirror geometry, emitter
energy, sensor noise, persistent lens drops."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.synthetic import lighting as L
from pipeline.synthetic import sensor
from pipeline.synthetic import world as W
from pipeline.synthetic.motion import flow, motion_blur
from pipeline.synthetic.optics import draw_emitters, lens_drops, project_emitters
from pipeline.synthetic.shadows import point_light_visibility, sun_visibility
from pipeline.synthetic.weather import fresnel_water

K = np.array([[200.0, 0.0, 80.0], [0.0, 200.0, 60.0], [0.0, 0.0, 1.0]])


def _boxes(centres, halves, yaws=None) -> W.Boxes:
    n = len(centres)
    return W.Boxes(
        np.asarray(centres, np.float64),
        np.zeros(n) if yaws is None else np.asarray(yaws, np.float64),
        np.asarray(halves, np.float64),
        np.full(n, W.FACADE, np.int32),
        np.full((n, 3), 0.5, np.float32),
        np.zeros((n, 4), np.float32),
        np.zeros(n, np.int64),
        np.zeros(n, np.float32),
    )


def _no_spheres() -> W.Spheres:
    return W.Spheres(np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int32), np.zeros((0, 3), np.float32), np.zeros(0))


def _scene(boxes, lamps=()):
    return SimpleNamespace(boxes=boxes, spheres=_no_spheres(), lamps=np.asarray(lamps, np.float64).reshape(-1, 3),
                           headlights=np.zeros((0, 3, 2)))


def _ground(xs, ys):
    gx, gy = np.meshgrid(np.asarray(xs, np.float32), np.asarray(ys, np.float32))
    pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size, np.float32)], -1)
    return pts, np.tile(np.array([[0, 0, 1]], np.float32), (len(pts), 1))


def test_a_lamp_behind_a_wall_lights_nothing_behind_it():
    # Lamp at x = 0, 5 m up; a wall (x in [2, 2.4], 4 m high, long in y) between it and the ground beyond.
    lamp = np.array([0.0, 0.0, 5.0])
    scene = _scene(_boxes([[2.2, 0.0, 2.0]], [[0.2, 30.0, 2.0]]), [lamp])
    pts, nrm = _ground(np.arange(-8.0, 16.0, 0.25), [0.0, 3.0, -5.0])
    lux = L.lamp_lux(scene, pts, nrm, lamp, 100.0, shadowed=1)[:, 0] / L.LAMP_COLOUR[0]
    x = pts[:, 0]
    # Behind the wall the segment to the lamp crosses it while still below the wall top (4 m): from the
    # ground at x it rises 5 m over x, so at the wall face nearer the point (x = 2.4) it is at 5 (x - 2.4) / x.
    height_at_wall = 5.0 * (x - 2.4) / np.maximum(x, 1e-3)
    hidden = (x > 2.4) & (height_at_wall < 4.0)
    assert hidden.sum() > 20
    assert np.all(lux[hidden] == 0.0)
    # In front of the wall the light is exactly the unshadowed lamp law I(psi) cos / (d^2 + softening).
    front = x < 1.9
    d = pts[front] - lamp
    dist = np.linalg.norm(d, axis=1)
    cos = -d[:, 2] / dist
    expected = L.lamp_intensity(cos) * cos / (dist**2 + L._NEAR_M2)
    np.testing.assert_allclose(lux[front], expected, rtol=1e-4)
    # Far beyond (x > 12 m), the ray clears the wall top again and the ground is lit.
    assert np.all(lux[x > 12.2] > 0) and np.all(lux[(x > 2.4) & (x < 11.8)] == 0)


def test_point_light_visibility_is_exact_for_boxes_in_every_direction():
    rng = np.random.default_rng(3)
    light = np.array([0.3, -0.2, 2.0])
    # One box off to the side; two straddling the azimuth cut at +-pi as seen from the light, their centres
    # just below +pi and just above -pi.
    centres = [[1.5, 1.0, 1.0], [-1.7, -0.15, 1.0], [-4.0, -0.25, 1.5]]
    halves, yaws = [[0.7, 0.4, 0.9], [0.3, 0.8, 1.2], [0.2, 0.6, 1.5]], [0.6, 0.2, -0.1]
    scene = _scene(_boxes(centres, halves, yaws))
    pts = rng.uniform([-6, -6, 0], [6, 6, 4], (2500, 3)).astype(np.float32)
    nrm = (light - pts) / np.linalg.norm(light - pts, axis=1, keepdims=True)  # always facing the light
    vis = point_light_visibility(scene, pts, nrm.astype(np.float32), light)
    # Brute force: sample the segments densely in each box frame, against the box shrunk and grown by 2 cm
    # (rays grazing an edge within that margin are not judged).
    t = np.linspace(0.0, 1.0, 1500)[None, :, None]
    seg = light + t * (pts[:, None, :] - light)

    def crosses(margin):
        out = np.zeros(len(pts), bool)
        for c_, h_, yaw in zip(centres, halves, yaws):
            c, s = np.cos(yaw), np.sin(yaw)
            rel = seg - np.asarray(c_)
            lx, ly = c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]
            h = np.asarray(h_) + margin
            out |= ((np.abs(lx) < h[0]) & (np.abs(ly) < h[1]) & (np.abs(rel[..., 2]) < h[2])).any(1)
        return out

    surely_blocked, maybe_blocked = crosses(-0.02), crosses(0.02)
    behind_the_cut = surely_blocked & (pts[:, 0] < -2.5)
    assert surely_blocked.sum() > 200 and behind_the_cut.sum() > 50
    assert np.all(vis[surely_blocked] == 0)
    assert np.all(vis[~maybe_blocked] == 1)


def test_the_shadow_of_a_box_lands_where_the_sun_direction_puts_it():
    el, az = np.radians(40.0), np.radians(30.0)
    sun = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    # A 1 x 1 m pillar, 3 m tall, standing on the ground at the origin.
    scene = _scene(_boxes([[0.0, 0.0, 1.5]], [[0.5, 0.5, 1.5]]))
    away = -sun[:2] / np.linalg.norm(sun[:2])  # the shadow falls away from the sun
    tip = 3.0 / np.tan(el)  # shadow length of the top face's centre beyond the pillar's centre
    along = np.array([0.5, 0.8, 0.95, 1.05, 1.3]) * tip  # 0.95 and 1.05: within the tip's blur, not tested
    side = np.array([-away[1], away[0]])
    pts = np.concatenate([
        np.stack([along * away[0], along * away[1], np.zeros(5)], -1),  # on the shadow's axis
        np.stack([0.5 * tip * away[0] + 2.0 * side[0], 0.5 * tip * away[1] + 2.0 * side[1], 0.0], -1)[None],  # aside
        np.stack([-2.0 * away[0], -2.0 * away[1], 0.0], -1)[None],  # on the sunny side
    ]).astype(np.float32)
    nrm = np.tile(np.array([[0, 0, 1]], np.float32), (len(pts), 1))
    vis = sun_visibility(scene, pts, nrm, sun)
    # The top face spans at most 0.71 m around its centre, so the shadow ends within 0.71 m of the tip.
    assert vis[0] == 0.0 and vis[1] == 0.0  # half-way and 80 % of the way to the tip: shadowed
    assert vis[4] == 1.0  # 30 % beyond the tip: lit
    assert vis[5] == 1.0 and vis[6] == 1.0  # beside the shadow, and on the sunny side
    # Exactly: a ground point is shadowed iff its ray to the sun crosses the pillar.
    grid, gn = _ground(np.linspace(-4, 8, 61), np.linspace(-6, 6, 61))
    vis = sun_visibility(scene, grid, gn, sun)
    t = np.linspace(0.0, 6.0 / sun[2], 3000)[None, :, None]
    ray = grid[:, None, :] + t * sun
    hit = ((np.abs(ray[..., 0]) < 0.5) & (np.abs(ray[..., 1]) < 0.5) & (ray[..., 2] < 3.0)).any(1)
    under = (np.abs(grid[:, 0]) <= 0.5) & (np.abs(grid[:, 1]) <= 0.5)
    assert hit[~under].sum() > 30
    assert np.array_equal(vis[~under] == 0, hit[~under])


def test_exposure_doubles_when_the_light_halves_below_the_caps():
    bright = np.full((48, 64, 3), 2000.0, np.float32)
    a, b = sensor.meter(bright, 16.0), sensor.meter(bright / 2, 16.0)
    assert a.gain == b.gain == 1.0 and b.time_s < 1 / 16
    assert b.time_s == pytest.approx(2 * a.time_s, rel=1e-6)
    # The mean clipped signal sits at the metering target.
    e = sensor.electrons(bright, a) / sensor.FULL_WELL_E
    assert float(e.mean()) == pytest.approx(sensor.METERING_TARGET, rel=1e-6)
    # In the dark the exposure time is capped by the frame period and the gain takes over, then stops.
    dark = np.full((48, 64, 3), 0.05, np.float32)
    c, d = sensor.meter(dark, 16.0), sensor.meter(dark / 2, 16.0)
    assert c.time_s == d.time_s == pytest.approx(1 / 16)
    assert d.gain == pytest.approx(2 * c.gain, rel=1e-6) or d.gain == sensor.MAX_GAIN
    darker = sensor.meter(dark / 100, 16.0)
    assert darker.gain == sensor.MAX_GAIN and darker.time_s == pytest.approx(1 / 16)
    # Incident metering (the fixed exposure of effects=False): a grey card under E lux lands at the target.
    fixed = sensor.incident_exposure(6000.0, 12.0)
    grey = np.float32(0.18 * 6000.0 / np.pi)
    assert sensor.electrons(grey, fixed) * fixed.gain / sensor.FULL_WELL_E == pytest.approx(sensor.METERING_TARGET)


def test_highlights_cap_the_exposure():
    scene = np.full((48, 64, 3), 1.0, np.float32)
    scene[:4] = 5000.0  # 8 % of the frame is a bright light
    e = sensor.meter(scene, 16.0)
    assert sensor.electrons(np.float32(5000.0), e) * e.gain <= sensor.FULL_WELL_E * 1.0001


def test_sensor_noise_has_the_shot_and_read_variance():
    exp = sensor.Exposure(0.01, 4.0)
    radiance = np.full((200, 300, 3), 5.0, np.float32)  # 40 electrons
    dn = sensor.capture(radiance, exp, np.random.default_rng(0)).astype(np.float64)
    e = 5.0 * sensor.ELECTRONS_PER_CD_S * 0.01
    scale = exp.gain * sensor.DN_PER_E
    assert dn.mean() == pytest.approx(sensor.BLACK_LEVEL_DN + e * scale, rel=0.01)
    assert dn.std() == pytest.approx(np.sqrt(e + sensor.READ_NOISE_E**2) * scale, rel=0.03)
    # Saturation at the ADC maximum; noise-free capture is the rounded expectation.
    assert sensor.capture(radiance * 1e4, exp, np.random.default_rng(0)).max() == sensor.ADC_MAX
    clean = sensor.capture(radiance, exp, None)
    assert np.all(clean == np.rint(sensor.BLACK_LEVEL_DN + e * scale))


def _pose(x: float) -> np.ndarray:
    t = np.eye(4)
    t[0, 3] = x
    return t


def test_motion_blur_length_equals_the_flow_over_the_exposure():
    h, w, z, speed, exposure = 120, 160, 5.0, 10.0, 0.02
    depth = np.full((h, w), z, np.float32)
    depth[:10] = 0.0  # a strip of sky
    # Camera translating along its x axis: points move left by f * v * dt / z; the sky does not move.
    f = flow(depth, K, _pose(0.0), _pose(speed * 0.01))
    np.testing.assert_allclose(f[20:, :, 0], -K[0, 0] * speed * 0.01 / z, rtol=1e-5)
    np.testing.assert_allclose(f[:10], 0.0, atol=1e-5)
    img = np.zeros((h, w, 3), np.float32)
    img[60, 80] = 1000.0
    out = motion_blur(img, depth, K, _pose(0.0), lambda dt: _pose(speed * dt), exposure, 64)
    row = out[60, :, 0]
    lit = np.flatnonzero(row > 1e-3)
    length = K[0, 0] * speed * exposure / z  # 8 px
    assert lit.max() - lit.min() == pytest.approx(length, abs=1.0)
    assert row.sum() == pytest.approx(1000.0, rel=1e-3)  # energy is conserved
    assert abs(0.5 * (lit.max() + lit.min()) - 80) <= 0.5  # centred on the mid-exposure position
    # A static camera (no pose_at) leaves the image untouched.
    assert np.array_equal(motion_blur(img, depth, K, _pose(0.0), None, exposure, 64), img)


def test_a_wet_road_mirrors_a_light_where_the_law_of_reflection_puts_it():
    # Camera 1.5 m above the road looking along +y (x right, y down, z forward), a lamp 6 m up, 40 m ahead.
    t_world_cam = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 1.5], [0, 0, 0, 1.0]])
    em = L.PointEmitters(np.array([[0.3, 40.0, 6.0]]), np.array([[100.0, 100.0, 100.0]], np.float32),
                         np.array([0.1]))
    _, u, v, z, dist, _, _ = project_emitters(em, K, t_world_cam, 160, 120, mirror_z=0.0)
    # The camera ray through the image of the mirrored lamp meets the road where incidence equals reflection:
    # at the fraction H / (H + h) of the way to the lamp's foot (similar triangles).
    ray = t_world_cam[:3, :3] @ np.array([(u[0] - K[0, 2]) / K[0, 0], (v[0] - K[1, 2]) / K[1, 1], 1.0])
    s = -1.5 / ray[2]
    hit = t_world_cam[:3, 3] + s * ray
    frac = 1.5 / (1.5 + 6.0)
    assert hit[1] == pytest.approx(40.0 * frac, rel=1e-9) and hit[0] == pytest.approx(0.3 * frac, abs=1e-9)
    # ... and the reflected path is as long as the camera-to-mirror-image distance.
    assert dist[0] == pytest.approx(np.linalg.norm([0.3, 40.0, -6.0 - 1.5]), rel=1e-9)


def test_fresnel_of_water():
    assert fresnel_water(np.array(1.0)) == pytest.approx(0.0204, abs=2e-4)
    assert fresnel_water(np.array(0.0)) == pytest.approx(1.0)
    cos = np.linspace(0, 1, 11)
    assert np.all(np.diff(fresnel_water(cos)) < 0)  # stronger at grazing angles


def test_emitter_discs_carry_their_luminous_energy():
    img = np.zeros((60, 80, 3), np.float32)
    radiance = np.array([[1000.0, 500.0, 100.0]], np.float32)
    for r in (0.3, 3.0):
        img[:] = 0
        draw_emitters(img, [40.3], [30.6], [r], radiance)
        np.testing.assert_allclose(img.sum((0, 1)), radiance[0] * np.pi * r * r, rtol=0.06)


def test_lens_drops_persist_and_slide_slowly():
    t0, dt = 12.0, 1 / 16
    a, b = lens_drops(7, t0), lens_drops(7, t0 + dt)
    assert len(a) >= 3
    same = [(da, db) for da in a for db in b if da.x == db.x and da.radius == db.radius]
    assert len(same) >= len(a) - 1  # at most one drop born or dried between two frames
    for da, db in same:
        assert 0.0 <= db.y - da.y <= 0.05 * dt
    later = lens_drops(7, t0 + 1.0)
    assert sum(any(d.x == e.x for e in later) for d in a) >= 1  # some drops live longer than a second
    assert lens_drops(7, t0) == a and lens_drops(8, t0) != a  # a function of (seed, time)


def _flat_road():
    from pipeline.synthetic.road import Junctions, Road

    jn = Junctions(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 2), bool), np.zeros(0))
    return Road(
        heading_knot_x=np.array([-500.0, 500.0]), heading_knot=np.zeros(2), height_x=np.array([0.0]),
        height_coef=np.zeros((1, 3)), section_x=np.array([-500.0, 500.0]),
        section_fill=np.array([[W.GRASS, W.GRASS]]), section_lanes=np.array([1]), width_x=np.array([-500.0, 500.0]),
        half_width_at_knots=np.full(2, 6.0), pavement_at_knots=np.full((2, 2), 3.0), junctions=jn,
        kerb_height=0.14, lane_width=3.5)


def test_the_wet_road_shows_a_lamp_at_its_mirror_image():
    """End to end (night-rain, noise-free): the brightest spot on a wet, flat road is the lamp's mirror
    image in the road plane, projected into the camera."""
    from pipeline.synthetic.render import render_view

    lamp = np.array([30.0, 0.5, 5.7])
    boxes = _boxes([lamp + [0.0, 0.0, 0.15]], [[0.3, 0.16, 0.07]])
    boxes = dataclasses.replace(boxes, material=np.full(1, W.LAMP, np.int32), emissive=np.ones(1, np.float32))
    scene = W.Scene(_flat_road(), boxes, _no_spheres(), lamp[None], np.zeros((0, 3, 2)))
    # Camera 1.5 m up looking along +x (camera x right = world -y, y down = world -z, z forward = world x).
    t_world_cam = np.array([[0.0, 0, 1, 0], [-1.0, 0, 0, 0], [0, -1.0, 0, 1.5], [0, 0, 0, 1.0]])
    r = render_view(scene, K, t_world_cam, 160, 120, "night-rain", 0, render_scale=1.0, effects=False)
    mirror = np.array([-lamp[1], -(-lamp[2] - 1.5), lamp[0]])  # the mirror image in camera coordinates
    u, v = K[0, 0] * mirror[0] / mirror[2] + K[0, 2], K[1, 1] * mirror[1] / mirror[2] + K[1, 2]
    road = r.rgb[85:].mean(-1)  # below the lit patch under the lamp (v ~ 70)
    peak = np.argwhere(road >= road.max() - 1e-6)
    assert road.max() > 0.5  # a bright reflection
    assert peak[:, 1].mean() == pytest.approx(u, abs=1.0)
    assert peak[:, 0].mean() + 85 == pytest.approx(v, abs=3.0)
