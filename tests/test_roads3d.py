"""Roads with heights: the road surface the tyres find, a car parked on a bank, the
neutral-steer speed of a banked circle, and the banking-aware speed profile."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import sim
import tracks
from sim.physics.plant import Plant, PlantSettings
from sim.physics.scene import ROAD_GROUP
from sim.studies.identify import braked_ticks

RADIUS = 100.0


def banked_circle(path, radius=RADIUS, slope=0.1, width=3.5):
    """A left-hand circle banked into the turn by atan(slope) (falling to the left)."""
    bank = math.atan(slope)
    length = 2 * math.pi * radius
    path.write_text(f'''<OpenDRIVE><header name="circle"/>
<road id="1" length="{length!r}" junction="-1"><planView>
<geometry s="0" x="0" y="0" hdg="0" length="{length!r}"><arc curvature="{1 / radius!r}"/>
</geometry></planView>
<lateralProfile><superelevation s="0" a="{-bank!r}" b="0" c="0" d="0"/></lateralProfile>
<lanes><laneSection s="0">
<left><lane id="1" type="driving"><width sOffset="0" a="{width}" b="0" c="0" d="0"/></lane></left>
<right><lane id="-1" type="driving"><width sOffset="0" a="{width}" b="0" c="0" d="0"/></lane>
</right></laneSection></lanes></road></OpenDRIVE>''')
    return path


@pytest.fixture(scope="module")
def circle(tmp_path_factory):
    return banked_circle(tmp_path_factory.mktemp("roads") / "circle.xodr")


def test_the_tyres_find_the_banked_surface(circle):
    track = tracks.load_track(str(circle))
    plant = Plant(track, PlantSettings())
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    groups = np.zeros(6, dtype=np.uint8)
    groups[ROAD_GROUP] = 1
    geom = np.zeros(1, dtype=np.int32)
    bank = math.atan(0.1)
    for i in (0, 300, 900):
        heading = track.heading[i]
        for offset in (-3.0, 0.0, 3.0):  # across the road: left is lower (banked inwards)
            x = track.x[i] - offset * math.cos(bank) * math.sin(heading)
            y = track.y[i] + offset * math.cos(bank) * math.cos(heading)
            hit = 10.0 - mujoco.mj_ray(m, d, np.array([x, y, 10.0]), np.array([0, 0, -1.0]),
                                      groups, 1, -1, geom)
            assert hit == pytest.approx(-offset * math.sin(bank), abs=2e-3)
            assert m.geom(geom[0]).name.startswith("road_surface")


def test_a_car_parked_on_a_10_percent_bank_stays_parked(circle):
    """Braked across a real banked road (the surface's own slope, not tilted gravity)."""
    track = tracks.load_track(str(circle))
    plant = Plant(track, PlantSettings())
    plant.place(float(track.x[0]), float(track.y[0]), float(track.heading[0]), 0.0)
    m, d = plant.model, plant.data
    chassis = m.joint("chassis").qposadr[0]
    roll = float(track.bank[0])  # level with the road: the bank is the car's roll
    d.qpos[chassis + 3:chassis + 7] = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    d.qpos[chassis + 2] = m.qpos0[chassis + 2] / math.cos(roll)
    mujoco.mj_forward(m, d)
    for _ in braked_ticks(plant, 1.0):
        pass
    start = d.qpos[chassis:chassis + 3].copy()
    for _ in braked_ticks(plant, 10.0):
        pass
    drift = float(np.hypot(*(d.qpos[chassis:chassis + 2] - start[:2])))
    assert drift < 2e-3, drift  # millimetres in 10 s
    assert abs(d.qpos[chassis + 2] - start[2]) < 2e-3
    loads = plant.tyres.wheel_loads()
    assert loads[0] > loads[1] and loads[2] > loads[3]  # the lower (left) wheels carry more


def test_at_the_neutral_speed_a_banked_circle_needs_no_side_force(circle):
    """v = √(g·R·tan β): the bank alone turns the car; the steering is the kinematic
    L/R and the tyres carry almost no lateral force. Faster, they must."""
    neutral = math.sqrt(tracks.GRAVITY * RADIUS * 0.1)
    forces = {}
    for speed in (neutral, 15.0):
        r = sim.run("gaydon", {"speed.v_max": speed, "speed.v_start": speed,
                               "speed.lateral_accel": 5.0, "simulation.time_limit": 40.0},
                    controller="lqr", track=str(circle))
        tr = r.run_result.trace
        late = slice(2000, 4000)
        forces[speed] = np.abs(tr.tyres[late, :, 2].mean(axis=0)).max()
        if speed == neutral:
            wheelbase = r.run_result.experiment.plant.car.geometry.wheelbase
            steer = tr["steer_applied"][late].mean()
            assert steer == pytest.approx(wheelbase / RADIUS, rel=0.03)
            # the offset is measured across the banked surface: the CG's position from the
            # circle's centre line, along the surface's lateral direction (−inwards)
            track = r.run_result.experiment.track
            radial = np.hypot(tr["x"][late], tr["y"][late] - RADIUS) - RADIUS
            bank = math.atan(0.1)
            across = -radial * math.cos(bank) + tr["z"][late] * math.sin(track.bank[0])
            np.testing.assert_allclose(tr["lateral_offset"][late], across, atol=2e-3)
    assert forces[neutral] < 20.0 and forces[15.0] > 300.0, forces


def test_the_speed_profile_counts_the_bank(circle):
    track = tracks.load_track(str(circle))
    limits = tracks.SpeedLimits(v_max=80.0, lateral_accel=1.5, v_start=5.0)
    banked = tracks.speed_profile(track, limits).speed.max()
    bank = math.atan(0.1)
    expected = math.sqrt((1.5 + tracks.GRAVITY * math.sin(bank)) * RADIUS / math.cos(bank))
    assert banked == pytest.approx(expected, rel=1e-3)
    flat = math.sqrt(1.5 * RADIUS)
    assert banked > 1.25 * flat  # 15.8 against 12.2 m/s


def test_gaydon_as_a_3d_road():
    """The scenario keys track.hills and track.banking (off by default)."""
    flat = tracks.gaydon()
    road = tracks.with_heights(flat, hills=10.0, banking=0.1)
    assert road.elevation.max() == pytest.approx(10.0, abs=1e-3) and road.elevation.min() == 0
    tight = int(np.argmax(np.abs(flat.curvature)))
    assert road.bank[tight] == pytest.approx(-0.1 * np.sign(flat.curvature[tight]))
    assert tracks.with_heights(flat) is flat  # off: the same flat track
    r = sim.run("gaydon", {"track.hills": 10.0, "track.banking": 0.1,
                           "simulation.time_limit": 60.0})
    tr = r.run_result.trace
    climbed = tr["z"] - tr["z"][0]  # the car rides the hills
    expected = np.interp(tr["s"], road.s, road.elevation)
    # within 10 cm of the road's own rise (the bank under an offset car, the springs)
    assert np.abs(climbed - expected).max() < 0.1 and climbed.max() > 2.5
    assert r.metrics["cross_track_max_m"] < 0.3
