"""The MuJoCo car: tyre slip that a user can see, the steering actuator, the state."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.identify import friction_limit, identify, steady_circle, steering_step
from sim.plant import Plant, PlantSettings
from sim.scene import SceneSettings, SteeringSettings, build_scene, load_car_spec
from sim.tyres import TyreSettings
from tracks import InputError


@pytest.fixture(scope="module")
def scheduled():
    return identify("scheduled", mus=(0.3, 0.6))


@pytest.fixture(scope="module")
def contact():
    return identify("contact", speeds=(10.0, 20.0), mus=(0.6,))


def test_scheduled_tyres_meet_their_cornering_stiffness(scheduled):
    for cf, cr in zip(scheduled["cornering_stiffness_front_n_per_rad"],
                      scheduled["cornering_stiffness_rear_n_per_rad"], strict=True):
        assert cf == pytest.approx(150e3, rel=0.10)
        assert cr == pytest.approx(180e3, rel=0.10)
    for k in scheduled["understeer_gradient_deg_per_g"]:
        assert 1.0 <= k <= 1.6


def test_contact_tyres_are_the_near_no_slip_reference(contact):
    for k in contact["understeer_gradient_deg_per_g"]:
        assert k < 0.3
    # Their stiffness grows with speed: the tell-tale of MuJoCo's default friction.
    cf = contact["cornering_stiffness_front_n_per_rad"]
    assert cf[1] > 1.5 * cf[0] > 1.5 * 300e3


def test_grip_limit_is_mu_g(scheduled):
    for item in scheduled["friction_limit"]:
        assert item["lateral_accel_max_mps2"] == pytest.approx(item["mu"] * 9.81, rel=0.05)


def test_steering_dead_time_matches_the_configured_delay(scheduled):
    assert abs(scheduled["steering_dead_time_s"] - 0.06) <= 0.005
    # first-order lag of 40 ms after the delay: 63 % near delay + lag (+ servo)
    assert 0.095 <= scheduled["steering_t63_s"] <= 0.125


@pytest.mark.parametrize("delay", [0.02, 0.075, 0.15])
def test_dead_time_follows_other_delays(delay):
    plant = Plant(None, PlantSettings(scene=SceneSettings(
        steering=SteeringSettings("lag", delay, 0.04))))
    dead, _ = steering_step(plant)
    assert abs(dead - delay) <= 0.005


def test_no_warnings_and_shallow_tyres(scheduled, contact):
    assert scheduled["mujoco_warnings"] == 0 and contact["mujoco_warnings"] == 0
    assert scheduled["max_penetration_m"] < 0.002


def test_calibration_follows_the_car_not_one_mass(tmp_path):
    """A heavier car (mass and inertia +30 %) gets its own scheduled softness and still
    meets the targets."""
    spec = load_car_spec()
    for body in spec.bodies:
        if body.name == "chassis":
            body.mass *= 1.3
            body.inertia = [v * 1.3 for v in body.inertia]
    path = tmp_path / "heavy.xml"
    path.write_text(spec.to_xml())
    plant = Plant(None, PlantSettings(scene=SceneSettings(
        steering=SteeringSettings("none"), model_path=path)))
    from sim.identify import single_track_fit

    pts = [steady_circle(plant, 15.0, 2.8 * a / 15.0**2) for a in (1.0, 2.0)]
    cf, cr, _ = single_track_fit(plant, pts)
    assert plant.car.geometry.mass > 2000
    assert cf == pytest.approx(150e3, rel=0.10) and cr == pytest.approx(180e3, rel=0.10)


def test_state_comes_from_qpos_and_qvel():
    plant = Plant(None, PlantSettings(tyres=TyreSettings("contact")))
    yaw = 0.7
    plant.place(3.0, -2.0, yaw, 12.0)
    st = plant.state()
    assert (st.x, st.y) == (3.0, -2.0)
    assert st.yaw == pytest.approx(yaw, abs=1e-12)
    assert st.vx == pytest.approx(12.0, abs=1e-12) and abs(st.vy) < 1e-12
    # Rolling along: yaw rate and lateral acceleration of a steady circle agree.
    for _ in range(300):
        plant.advance(0.03, 200.0, (1.0,) * 4, 5)
    st = plant.state()
    assert st.lateral_accel == pytest.approx(st.vx * st.yaw_rate, rel=0.05)
    assert st.steering == pytest.approx(0.03, abs=2e-3)
    assert all(w > 0 for w in st.wheel_speeds)


def test_same_inputs_replay_bit_identically():
    def drive():
        plant = Plant(None, PlantSettings())
        plant.place(0.0, 0.0, 0.0, 15.0)
        out = []
        for k in range(200):
            plant.advance(0.02 * math.sin(0.05 * k), 300.0, (0.8, 0.8, 0.6, 0.6), 5)
            out.append(plant.data.qpos.copy())
        return np.array(out)

    assert np.array_equal(drive(), drive())


def test_friction_map_lowers_the_ceiling():
    plant = Plant(None, PlantSettings(scene=SceneSettings(steering=SteeringSettings("none"))))
    assert friction_limit(plant, 0.3) < 0.35 * 9.81


def test_ackermann_inner_wheel_steers_more():
    plant = Plant(None, PlantSettings(tyres=TyreSettings("contact")))
    left, right = plant.car.ackermann(0.1)
    assert left > 0.1 > right > 0
    g = plant.car.geometry
    # Both wheels point at the same turn centre on the rear-axle line.
    r = g.wheelbase / math.tan(0.1)
    assert math.tan(left) == pytest.approx(g.wheelbase / (r - g.track_width / 2))
    assert math.tan(right) == pytest.approx(g.wheelbase / (r + g.track_width / 2))


def test_scene_has_the_road_mesh_as_visual_geometry():
    import tracks

    model, _ = build_scene(tracks.gaydon(), SceneSettings())
    road = model.geom("track_road")
    assert road.contype[0] == 0 and road.conaffinity[0] == 0
    assert model.geom("floor").type[0] == mujoco.mjtGeom.mjGEOM_PLANE


BAD_MODELS = [
    ("missing", None, "no such model file"),
    ("broken.xml", "<mujoco><worldbody><body></mujoco>", "invalid MJCF"),
    ("nocar.xml", "<mujoco><worldbody><body name='box'><freejoint/><geom size='1'/></body>"
     "</worldbody></mujoco>", "lacks chassis"),
]


@pytest.mark.parametrize("name,text,message", BAD_MODELS)
def test_bad_model_files_are_input_errors(tmp_path, name, text, message):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(InputError, match=message) as err:
        load_car_spec(path)
    assert str(path) in str(err.value)
