"""Sensors and the state estimator: the noise, rates and latencies read back from a run's
own trace, the EKF's accuracy and consistency, seeding, bad settings."""

from __future__ import annotations

import math
import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from sim.experiment.closed_loop import Experiment, run
from sim.experiment.metrics import compute_metrics, estimation_metrics, noise_share_per_lap
from sim.experiment.scenario import load_scenario
from sim.sensing.analysis import allan_deviation, latency, noise_figures, sample_period
from sim.sensing.sensors import PRESETS
from tracks import InputError


@cache
def drive(name: str, *overrides: str, controller: str | None = None,
          max_ticks: int | None = None):
    exp = Experiment.build(load_scenario(name, list(overrides)), controller=controller)
    return run(exp, max_ticks=max_ticks)


def test_the_defaults_read_the_true_state_without_any_sensor_model():
    result = drive("gaydon", max_ticks=50)
    assert result.experiment.sensing is False and result.experiment.estimator is None
    assert result.trace.sensing is None
    assert not any(name.startswith(("meas_", "est_")) for name in result.trace.columns())


# Distinct periods and latencies on every channel (whole control periods), noise on each
# so that every sample differs from the one before; the heading's and the wheels' noise
# below what their signals change by in a tick, which the lag is read from (the IMU keeps
# its automotive noise).
TIMING = ("sensors.preset=\"automotive\"", "sensors.imu_period=0.02",
          "sensors.imu_latency=0.03", "sensors.localisation_period=0.1",
          "sensors.localisation_latency=0.05", "sensors.wheel_period=0.04",
          "sensors.wheel_latency=0.02", "sensors.steering_period=0.03",
          "sensors.steering_latency=0.01", "sensors.steering_resolution=0",
          "sensors.steering_noise=1e-5", "sensors.heading_noise=1e-5",
          "sensors.wheel_noise=1e-4")


@pytest.mark.parametrize("true, measured, period, delay", [
    ("yaw_rate", "meas_yaw_rate", 2, 3), ("true_ax", "meas_ax", 2, 3),
    ("lateral_accel", "meas_ay", 2, 3), ("x", "meas_x", 10, 5), ("y", "meas_y", 10, 5),
    ("yaw", "meas_yaw", 10, 5), ("true_wheel_fl", "meas_wheel_fl", 4, 2),
    ("true_wheel_rr", "meas_wheel_rr", 4, 2), ("steer_applied", "meas_steering", 3, 1)])
def test_each_channel_samples_at_its_rate_and_arrives_at_its_latency(true, measured, period,
                                                                      delay):
    """From the trace alone: the ticks between new samples, and the lag of the
    cross-correlation peak between the true and the measured signal."""
    tr = drive("gaydon", *TIMING, max_ticks=4000).trace  # into the first corners
    assert sample_period(tr[measured]) == period
    assert latency(tr[true], tr[measured], period) == delay


def test_the_same_seed_gives_the_same_run_and_another_seed_other_noise():
    a = drive("gaydon", 'sensors.preset="automotive"', max_ticks=300).trace
    b = drive("gaydon", 'sensors.preset="automotive"', "seed=0", max_ticks=300).trace
    c = drive("gaydon", 'sensors.preset="automotive"', "seed=7", max_ticks=300).trace
    assert a.sha256() == b.sha256()
    assert not np.array_equal(a["meas_yaw_rate"], c["meas_yaw_rate"])
    # under estimator.mode truth the noise never reaches the car
    assert np.array_equal(a["yaw_rate"], c["yaw_rate"])


@pytest.mark.parametrize("override, key, allowed", [
    ("sensors.gyro_noise=-0.5", "sensors.gyro_noise", "≥ 0"),
    ("sensors.gyro_noise=-2", "sensors.gyro_noise", "[-1, 1000]"),
    ("sensors.imu_period=0.003", "sensors.imu_period", "physics steps"),
    ("sensors.localisation_latency=0.014", "sensors.localisation_latency",
     "control periods"),
    ('sensors.preset="perfect"', "sensors.preset", "automotive"),
    ('estimator.mode="kalman"', "estimator.mode", "ekf"),
])
def test_bad_sensor_settings_name_the_key_and_what_is_allowed(override, key, allowed):
    with pytest.raises(InputError) as err:
        load_scenario("gaydon", [override])
    assert str(err.value.location) == key and allowed in err.value.message


def test_a_bad_sensor_setting_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sim", "run", "--set",
                          "sensors.wheel_noise=-0.1", "--no-record", "--quiet"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "sensors.wheel_noise" in lines[0], out.stderr


def test_a_users_estimator_class_from_a_file(tmp_path):
    (tmp_path / "dead_reckoning.py").write_text(
        "class WheelsAndPose:\n"
        "    def reset(self, r):\n"
        "        pass\n"
        "    def step(self, r):\n"
        "        vx = 0.25 * sum(r.wheel_speeds) * 0.33\n"
        "        return vx, 0.0, r.yaw_rate, r.x, r.y, r.yaw\n")
    spec = f"{tmp_path / 'dead_reckoning.py'}:WheelsAndPose"
    tr = drive("gaydon-sensors", f'estimator.mode="{spec}"', max_ticks=200).trace
    assert np.all(tr["est_vy"] == 0.0) and np.all(np.isnan(tr["nees"]))
    assert np.array_equal(tr["est_x"], tr["meas_x"])


def test_the_ekf_tracks_vy_and_stays_consistent():
    """The first 20 s of gaydon-sensors (the first corners at 12–15 m/s). The bounds hold
    for the single-track process model (vy error 3.4 mm/s RMS, NEES inside its 95 %
    bounds 92 % of the time) and fail without its v̇y (vy a random walk: 29 mm/s)."""
    m = estimation_metrics(drive("gaydon-sensors", max_ticks=2000).trace)
    assert m["vy_error_rms_mps"] < 0.01 and m["heading_error_rms_rad"] < 0.002
    assert m["lateral_error_rms_m"] < 0.02
    assert m["nees_inside_fraction"] >= 0.9


def test_the_compiled_covariance_arithmetic_is_the_kalman_filters():
    from sim.sensing._ekf import predict, update

    rng = np.random.default_rng(5)
    A = rng.standard_normal((7, 7))
    P = A @ A.T + 7 * np.eye(7)
    F, Q = np.eye(7) + 0.1 * rng.standard_normal((7, 7)), np.diag(rng.random(7))
    expected = F @ P @ F.T + Q
    predict(P, F, Q, 7)
    np.testing.assert_allclose(P, expected, rtol=1e-12)
    z = rng.standard_normal(7)
    h = np.zeros(7)
    h[2] = h[6] = 1.0  # the gyro: r + b
    gain = P @ h / (h @ P @ h + 0.3)
    z_expected, P_expected = z + 0.2 * gain, P - np.outer(gain, P @ h)
    update(P, z, 2, 6, 0.2, 0.3)
    np.testing.assert_allclose(z, z_expected, rtol=1e-12)
    np.testing.assert_allclose(P, P_expected, rtol=1e-12, atol=1e-15)


def _single_track_reference(z, P, F, Q, params, delta, ax):
    """The filter's prediction as it was written in Python before it moved to C."""
    T, m, Iz, lf, lr, Cf, Cr, min_speed, vy_dynamics = params.tolist()
    vx, vy, r, X, Y, psi, b = z.tolist()
    u = vx if vx > min_speed else min_speed
    cos_d = math.cos(delta)
    alpha_f = delta - (vy + lf * r) / u
    alpha_r = -(vy - lr * r) / u
    Fyf, Fyr = Cf * alpha_f, Cr * alpha_r
    c, s = math.cos(psi), math.sin(psi)
    vy_dot = (Fyf * cos_d + Fyr) / m - r * vx if vy_dynamics else 0.0
    r_dot = (lf * Fyf * cos_d - lr * Fyr) / Iz
    fast = 1.0 if vx > min_speed else 0.0
    dFf_dvx = fast * Cf * (vy + lf * r) / (u * u)
    dFr_dvx = fast * Cr * (vy - lr * r) / (u * u)
    dFf_dvy, dFr_dvy = -Cf / u, -Cr / u
    dFf_dr, dFr_dr = -Cf * lf / u, Cr * lr / u
    F[0, 1], F[0, 2] = r * T, vy * T
    if vy_dynamics:
        F[1, 0] = ((dFf_dvx * cos_d + dFr_dvx) / m - r) * T
        F[1, 1] = 1.0 + (dFf_dvy * cos_d + dFr_dvy) / m * T
        F[1, 2] = ((dFf_dr * cos_d + dFr_dr) / m - vx) * T
    F[2, 0] = (lf * dFf_dvx * cos_d - lr * dFr_dvx) / Iz * T
    F[2, 1] = (lf * dFf_dvy * cos_d - lr * dFr_dvy) / Iz * T
    F[2, 2] = 1.0 + (lf * dFf_dr * cos_d - lr * dFr_dr) / Iz * T
    F[3, 0], F[3, 1], F[3, 5] = c * T, -s * T, (-vx * s - vy * c) * T
    F[4, 0], F[4, 1], F[4, 5] = s * T, c * T, (vx * c - vy * s) * T
    F[5, 2] = T
    z[:] = (vx + (ax + r * vy) * T, vy + vy_dot * T, r + r_dot * T,
            X + (vx * c - vy * s) * T, Y + (vx * s + vy * c) * T,
            (psi + r * T + math.pi) % (2.0 * math.pi) - math.pi, b)
    A = [[sum(F[i, k] * P[k, j] for k in range(7)) for j in range(7)] for i in range(7)]
    P[:] = [[sum(A[i][k] * F[j, k] for k in range(7)) + Q[i, j] for j in range(7)]
            for i in range(7)]  # summed in the C loops' order


@pytest.mark.parametrize("vx, vy_dynamics", [(14.0, 1.0), (0.4, 1.0), (9.0, 0.0)])
def test_the_compiled_prediction_is_the_single_track_model_bit_for_bit(vx, vy_dynamics):
    """State, Jacobian and covariance equal to the last bit the Python they replaced, so
    the runs' traces do not change (above and below the minimum speed, without v̇y, ψ
    across ±π)."""
    from sim.sensing._ekf import single_track

    rng = np.random.default_rng(11)
    params = np.array([0.01, 1500.0, 2500.0, 1.2, 1.5, 9e4, 1.1e5, 1.0, vy_dynamics])
    for _ in range(20):
        z = np.array([vx, *rng.standard_normal(4), math.pi - 1e-3 * rng.random(),
                      1e-3 * rng.standard_normal()])
        A = rng.standard_normal((7, 7))
        P = A @ A.T + 7 * np.eye(7)
        Q = np.diag(rng.random(7))
        delta, ax = 0.05 * rng.standard_normal(), rng.standard_normal()
        z_ref, P_ref, F_ref, F = z.copy(), P.copy(), np.eye(7), np.eye(7)
        _single_track_reference(z_ref, P_ref, F_ref, Q, params, delta, ax)
        pose = single_track(z, P, F, Q, params, delta, ax)
        assert z.tobytes() == z_ref.tobytes() and F.tobytes() == F_ref.tobytes()
        assert P.tobytes() == P_ref.tobytes() and pose == tuple(z_ref[3:6].tolist())


class _ReferenceStep:
    """The filter's tick as it was written in Python before it moved to C (on the module's
    compiled prediction and update, which the tests above check on their own)."""

    def __init__(self, ekf):
        from sim.sensing._ekf import single_track, update

        self.ekf, self.history, self.ticks = ekf, [], 0
        self.predict, self.update = single_track, update

    def step(self, r):
        e, z, P = self.ekf, self.ekf.state, self.ekf.covariance
        wrap = lambda a: (a + math.pi) % (2.0 * math.pi) - math.pi  # noqa: E731
        self.history.append(self.predict(z, P, e._F, e.Q, e._params, r.steering, r.ax))
        if r.imu_new:
            self.update(P, z, 2, 6, r.yaw_rate - (z[2] + z[6]), e.r_gyro)
        if r.wheels_new:
            w = r.wheel_speeds
            vx_wheels = (w[0] + w[1] + w[2] + w[3]) * 0.25 * e.wheel_radius
            self.update(P, z, 0, -1, vx_wheels - z[0], e.r_wheels)
        if r.position_new:
            lag = int(round(r.position_age / e.period))
            past = self.history[-1 - lag] if lag < len(self.history) else self.history[0]
            self.update(P, z, 3, -1, r.x - past[0], e.r_position)
            self.update(P, z, 4, -1, r.y - past[1], e.r_position)
            self.update(P, z, 5, -1, wrap(r.yaw - past[2]), e.r_heading)
            z[5] = wrap(z[5])
            keep = 2 * lag + 2
            if len(self.history) > keep:
                del self.history[:-keep]
        self.ticks += 1
        if self.ticks % 64 == 0:
            P += P.T
            P *= 0.5
        return tuple(z.tolist()[:6])


@pytest.mark.parametrize("scenario, overrides", [
    ("gaydon-sensors", []), ("gaydon-gnss", []),
    ("gaydon-gnss", ["sensors.localisation_latency=0.3"])])
def test_the_compiled_filter_step_is_the_python_step_bit_for_bit(scenario, overrides):
    """A run's own readings (RTK at 50 ms, GNSS at 100 ms latency, and at 300 ms: older
    than the sample period, so the ring must reach back past the last sample; the wheels
    a tick or two late) through the compiled step and through the Python it replaced: the
    same estimate, state and covariance every tick, across a pickling mid-run."""
    import copy
    import pickle

    exp = Experiment.build(load_scenario(scenario, overrides))
    readings, step = [], exp.estimator.step

    def keeping(r):
        readings.append(copy.copy(r))
        return step(r)

    exp.estimator.step = keeping
    run(exp, max_ticks=700)
    assert sum(r.position_new for r in readings) >= 60
    compiled = Experiment.build(load_scenario(scenario, overrides)).estimator
    python = Experiment.build(load_scenario(scenario, overrides)).estimator
    compiled.reset(readings[0])
    python.reset(readings[0])
    reference = _ReferenceStep(python)
    for k, r in enumerate(readings):
        if k == len(readings) // 2:  # mid-run, its ring full: a copy goes on alike
            compiled = pickle.loads(pickle.dumps(compiled))
        assert compiled.step(r) == reference.step(r)
        assert compiled.state.tobytes() == python.state.tobytes()
        assert compiled.covariance.tobytes() == python.covariance.tobytes()


@pytest.mark.parametrize("age", [math.nan, math.inf, -0.01])
def test_the_compiled_filter_step_refuses_an_impossible_localisation_age(age):
    """Before it changes anything: the estimate and covariance stay as they were."""
    from sim.sensing.sensors import Readings

    ekf = Experiment.build(load_scenario("gaydon-sensors")).estimator
    ekf.reset(Readings(x=3.0, y=4.0, yaw=0.5, wheel_speeds=(30.0,) * 4))
    before = ekf.state.tobytes(), ekf.covariance.tobytes()
    with pytest.raises(ValueError, match="position_age"):
        ekf.step(Readings(x=3.1, y=4.0, yaw=0.5, position_age=age,
                          wheel_speeds=(30.0,) * 4))
    assert (ekf.state.tobytes(), ekf.covariance.tobytes()) == before
    huge = Readings(x=3.1, y=4.0, yaw=0.5, position_age=1e300, wheel_speeds=(30.0,) * 4)
    assert all(map(math.isfinite, ekf.step(huge)))  # older than the ring: its oldest pose


def test_the_filter_pickles_and_copies_with_its_compiled_part_rebound():
    """An experiment's estimator survives pickling and deep copies (its compiled filter
    bound to the copy's own arrays): the copy steps on as the original does."""
    import copy
    import pickle

    from sim.sensing.sensors import Readings

    ekf = Experiment.build(load_scenario("gaydon-sensors")).estimator
    ekf.reset(Readings(yaw_rate=0.1, x=3.0, y=4.0, yaw=0.5,
                       wheel_speeds=(30.0, 30.0, 30.0, 30.0)))
    ekf.step(Readings(yaw_rate=0.1, wheel_speeds=(30.0, 30.0, 30.0, 30.0)))
    r = Readings(time=0.01, yaw_rate=0.11, ax=0.3, x=3.1, y=4.0, yaw=0.5,
                 position_age=0.05, wheel_speeds=(30.2, 30.1, 30.3, 30.2), steering=0.01)
    before = ekf.state.copy()
    twins = [copy.deepcopy(ekf), pickle.loads(pickle.dumps(ekf))]
    stepped = [(twin.step(r), twin.covariance.tobytes()) for twin in twins]
    assert np.array_equal(ekf.state, before)  # each copy's filter works on its own arrays
    assert stepped == [(ekf.step(r), ekf.covariance.tobytes())] * 2
    assert not np.array_equal(ekf.state, before)


class _ReferenceSensors:
    """The suite's tick as it was written in Python before it moved to C."""

    def __init__(self, s, seed: int):
        from sim.sensing.sensors import BLOCK, SENSOR_STREAM

        self.s = s
        rngs = [np.random.default_rng([seed, SENSOR_STREAM, c]) for c in range(6)]
        self.blocks = [iter(()) for _ in range(6)]

        def normal(c: int) -> float:
            for value in self.blocks[c]:
                return value
            self.blocks[c] = iter(rngs[c].standard_normal(BLOCK).tolist())
            return next(self.blocks[c])

        self.n = normal
        f = s.figures
        self.gyro_bias = f["gyro_bias"] * normal(0)
        self.accel_bias = [f["accel_bias"] * normal(1), f["accel_bias"] * normal(2)]
        self.queues: list[list] = [[], [], [], []]
        self.held: dict = {}

    def sample(self, k: int, t) -> dict:
        s, n, q, r = self.s, self.n, self.queues, self.held
        channels = (s.imu, s.loc, s.wheels, s.steer)
        if k % s.imu.period == 0:
            if k > 0:
                self.gyro_bias += s.gyro_walk * n(0)
                self.accel_bias[0] += s.accel_walk * n(1)
                self.accel_bias[1] += s.accel_walk * n(2)
            q[0].append((t.yaw_rate + self.gyro_bias + s.gyro_sigma * n(0),
                         t.ax + self.accel_bias[0] + s.accel_sigma * n(1),
                         t.ay + self.accel_bias[1] + s.accel_sigma * n(2)))
        if k % s.loc.period == 0:
            ps = s.position_sigma
            q[1].append((t.x + ps * n(3), t.y + ps * n(3), t.yaw + s.heading_sigma * n(3), k))
        if k % s.wheels.period == 0:
            q[2].append(tuple(w + s.wheel_sigma * n(4) for w in t.wheel_speeds))
        if k % s.steer.period == 0:
            delta = t.steering + s.steer_sigma * n(5)
            if s.resolution > 0.0:
                delta = s.resolution * round(delta / s.resolution)
            q[3].append((delta,))
        got = [q[i].pop(0) if k >= c.latency and (k - c.latency) % c.period == 0 and q[i]
               else None for i, c in enumerate(channels)]
        r["imu_new"], r["position_new"], r["wheels_new"] = (g is not None for g in got[:3])
        if got[0] is not None:
            r["yaw_rate"], r["ax"], r["ay"] = got[0]
        if got[1] is not None:
            r["x"], r["y"], r["yaw"], taken = got[1]
            r["position_age"] = (k - taken) * s.period
        if got[2] is not None:
            r["wheel_speeds"] = got[2]
        if got[3] is not None:
            r["steering"] = got[3][0]
        r["time"] = k * s.period
        return r


@pytest.mark.parametrize("preset", ["automotive", "degraded"])
def test_the_compiled_sensors_are_the_python_model_bit_for_bit(preset):
    """Every reading of 3000 ticks equal to the last bit (signed zeros included) to the
    Python the compiled suite replaced, on distinct periods and latencies, the steering
    quantised around zero."""
    from dataclasses import fields

    from sim.sensing.sensors import Readings, Sensors, Truth

    figures = dict(PRESETS[preset], imu_period=0.02, imu_latency=0.03,
                   localisation_latency=0.2, wheel_latency=0.05, steering_period=0.03,
                   steering_latency=0.01)
    sensors, rng = Sensors(figures, 0.01, 7, 0.33), np.random.default_rng(2)
    reference = _ReferenceSensors(sensors, 7)
    for k in range(3000):
        t = Truth(*rng.standard_normal(9).tolist(),
                  wheel_speeds=tuple((30 + rng.standard_normal(4)).tolist()))
        t.steering *= 1e-4  # within a quantum or two of zero
        if k == 0:
            sensors.start(t)
            reference.held.update({f.name: getattr(sensors.readings, f.name)
                                   for f in fields(Readings)})
        got, want = sensors.sample(k, t), reference.sample(k, t)
        for name, value in want.items():
            assert np.asarray(getattr(got, name), dtype=float).tobytes() == \
                np.asarray(value, dtype=float).tobytes(), (k, name)
        assert sensors.gyro_bias == reference.gyro_bias


def test_the_allan_deviation_recovers_white_noise_and_a_random_walk():
    """The analysis itself, on synthetic noise of known figures (the run's check below
    relies on it)."""
    rng = np.random.default_rng(3)
    dt, N, K = 0.01, 2e-4, 2e-3
    n = 200_000
    e = N / math.sqrt(dt) * rng.standard_normal(n) + \
        np.cumsum(K * math.sqrt(dt) * rng.standard_normal(n))
    N_fit, K_fit = noise_figures(e, dt, np.array([0.05, 0.1, 0.2, 0.5, 1.0, 2.0]))
    assert abs(N_fit / N - 1) < 0.05 and abs(K_fit / K - 1) < 0.05
    white = N / math.sqrt(dt) * rng.standard_normal(n)
    assert abs(allan_deviation(white, dt, np.array([1.0]))[0] / N - 1) < 0.05


# -- long: a whole lap ------------------------------------------------------------------

@pytest.mark.slow
def test_the_gyro_noise_read_back_from_a_laps_trace():
    """A lap on the automotive sensors, read as the truth (the noise stays out of the
    loop), with a bias random walk K large enough that one lap pins it: the yaw rate's
    error (measured − true) has the Allan deviation at 1 s the figures predict,
    √(N² + K²/3), and the fitted K within 10 %."""
    walk = 0.005
    result = drive("gaydon", 'sensors.preset="automotive"', f"sensors.gyro_bias_walk={walk}",
                   controller="pure-pursuit")
    tr = result.trace
    assert result.status == "finished" and tr.ticks * 0.01 > 200
    error = tr["meas_yaw_rate"] - tr["yaw_rate"]
    N = PRESETS["automotive"]["gyro_noise"]
    adev = allan_deviation(error, 0.01, np.array([1.0]))[0]
    assert abs(adev / math.sqrt(N ** 2 + walk ** 2 / 3) - 1) < 0.1
    _, K = noise_figures(error, 0.01, np.array([0.05, 0.1, 0.2, 0.5, 1.0, 2.0]))
    assert abs(K / walk - 1) < 0.1


@pytest.mark.slow
def test_the_gyro_white_noise_density_from_a_laps_trace():
    """The automotive gyro with its bias held still: Allan deviation at 1 s = N ± 10 %."""
    tr = drive("gaydon", 'sensors.preset="automotive"', "sensors.gyro_bias_walk=0",
               controller="pure-pursuit").trace
    error = tr["meas_yaw_rate"] - tr["yaw_rate"]
    N = PRESETS["automotive"]["gyro_noise"]
    assert abs(allan_deviation(error, 0.01, np.array([1.0]))[0] / N - 1) < 0.1


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["emrac", "lqr", "pure-pursuit", "stanley"])
def test_every_controller_finishes_on_the_automotive_sensors(controller):
    result = drive("gaydon-sensors", controller=controller)
    m = compute_metrics(result)
    assert m["status"] == "finished"
    est = m["estimation"]
    assert est["vy_error_rms_mps"] < 0.01 and est["heading_error_rms_rad"] < 0.002
    assert est["nees_inside_fraction"] >= 0.9


@pytest.mark.slow
def test_without_sigma_modification_emracs_gains_drift_on_noisy_measurements():
    """beyond-noise: the noise's share of EMRAC's adapted state gain in each lap,
    ‖ΔK̄ − ΔK̄ideal‖ (the lap's mean ΔK against the same controller's on ideal sensors,
    which takes out its adaptation to the tyres and the bank: without σ that part alone
    grows 1.6× over the seven laps, converging, noise or not). Lap 1 is the warm-up: ΔK
    starts at 0 and σ's time constant is 1/σ = 20 s, 0.4 of a lap (on ideal sensors the
    default's lap 2 is its lap 7 within 0.1 %). From lap 2 to the last lap completed
    (σ = 0 may spin in the seventh on some seeds: then its sixth), with σ = 0 and no
    switching action the share grows lap after lap, to at least 2× lap 2's; with the
    defaults every lap's stays within 10 % of lap 2's (σ's leak towards the design holds
    it: removing the leak from the law fails this)."""
    ideal = ('sensors.preset="ideal"', 'estimator.mode="truth"')
    bare = ("adaptation.leakage=0", "adaptation.switching_rate=0")

    def share(*overrides: str) -> tuple[dict, list[float]]:
        noisy = compute_metrics(drive("beyond-noise", *overrides))
        clean = compute_metrics(drive("beyond-noise", *overrides, *ideal))
        assert clean["status"] == "finished" and len(clean["gain_per_lap"]) == 7
        return noisy, noise_share_per_lap(noisy["gain_per_lap"], clean["gain_per_lap"])

    default, held = share()
    _, grown = share(*bare)  # its status: it may spin (the drift); its laps say how far
    assert default["status"] == "finished" and len(held) == 7
    assert len(grown) >= 6  # the laps it completed before the drift spun the car
    grown, held = grown[1:], held[1:]  # lap 1: the warm-up
    assert all(b > a for a, b in zip(grown, grown[1:], strict=False))
    assert grown[-1] >= 2.0 * grown[0]
    assert all(abs(h / held[0] - 1.0) <= 0.1 for h in held)
