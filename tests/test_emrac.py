"""EMRAC, its design and the planner, on a linear single-track plant (no MuJoCo)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from linear_plant import corner_profile, simulate

import emrac
from emrac import DesignSchedule, Emrac, LookAhead, LookAheadPlanner, VehicleParams, design

BMW5 = VehicleParams(mass=1564, yaw_inertia=2230, lf=1.268, lr=1.620,
                     cornering_stiffness_front=140e3, cornering_stiffness_rear=140e3)
NOMINAL = VehicleParams()


def planner_for(p: VehicleParams) -> LookAheadPlanner:
    return LookAheadPlanner(LookAhead(), p.lr, p.max_curvature)


def test_model_matrices_equal_hand_derived_values():
    p, vx = BMW5, 20.0
    A, B, E = emrac.lateral_model(p, vx)
    m, iz, lf, lr, c = 1564.0, 2230.0, 1.268, 1.620, 140e3
    expected = np.zeros((5, 5))
    expected[0, 0] = -2 * c / (m * vx)
    expected[0, 1] = -vx - (lf - lr) * c / (m * vx)
    expected[1, 0] = -(lf - lr) * c / (iz * vx)
    expected[1, 1] = -(lf**2 + lr**2) * c / (iz * vx)
    expected[0, 4], expected[1, 4] = c / m, lf * c / iz
    expected[2, 0], expected[2, 3], expected[3, 1] = 1.0, vx, 1.0
    expected[4, 4] = -10.0
    np.testing.assert_allclose(A, expected, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(B, [0, 0, 0, 0, 10.0])
    np.testing.assert_allclose(E, [0, 0, 0, -vx, 0])
    # τsa = 0: the actuator state is dropped and the command enters the tyres directly.
    A4, B4, _ = emrac.lateral_model(dataclasses.replace(p, actuator_model="none",
                                                        actuator_time_constant=0.0), vx)
    assert A4.shape == (4, 4)
    np.testing.assert_allclose(B4, [c / m, lf * c / iz, 0, 0])
    # Padé: δa = 2z − u, ż = (2/τ)(u − z); at DC the gain is one.
    Ap, Bp, _ = emrac.lateral_model(dataclasses.replace(p, actuator_model="pade"), vx)
    np.testing.assert_allclose(Bp[[0, 1, 4]], [-c / m, -lf * c / iz, 20.0])
    np.testing.assert_allclose(Ap[0, 4], 2 * c / m)


def _hamiltonian_lqr(A, B, Q, r):
    """LQR gain from the stable invariant subspace of the Hamiltonian (not scipy's Riccati
    solver the design uses): u = K x with K = −r⁻¹ Bᵀ S, S = X₂ X₁⁻¹."""
    n = len(A)
    H = np.block([[A, -np.outer(B, B) / r], [-Q, -A.T]])
    values, vectors = np.linalg.eig(H)
    stable = vectors[:, values.real < 0]
    S = np.real(stable[n:] @ np.linalg.inv(stable[:n]))
    return -(B @ S) / r


def test_reference_design_is_the_lqr_of_its_model():
    """K0 is the LQR gain of the model's (A, B) and the design weights, computed here by
    another route; KR0 gives zero steady-state ηe; Am = A + B K0."""
    for p, vx in ((BMW5, 20.0), (NOMINAL, 12.0), (NOMINAL, 30.0)):
        d = design(p, vx)
        A, B, E = emrac.lateral_model(p, vx)
        w = emrac.DesignWeights()
        K = _hamiltonian_lqr(A, B, np.diag(w.state_weights[:len(A)]), w.input_weight)
        np.testing.assert_allclose(d.K0, K, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(d.Am, A + np.outer(B, K), atol=1e-9)
        x_ss = -np.linalg.solve(d.Am, B * d.KR0 + E)
        assert abs(x_ss[2]) < 1e-12


def test_reference_design_matches_the_reference_figures():
    """The reference figures given with the design (to three decimals, for IPG CarMaker's
    "BMW 5" data set and for the nominal car, as the design was specified): each is matched
    to half a unit of its last printed digit (5e-4, widened to 6e-4 for the rounding of the
    parameters)."""
    d = design(BMW5, 20.0)
    np.testing.assert_allclose(d.K0, [-0.030, -0.104, -0.200, -1.968, -0.786], atol=6e-4)
    assert pytest.approx(8.685, abs=1e-3) == d.KR0
    eig = np.sort_complex(np.linalg.eigvals(d.Am))
    np.testing.assert_allclose(eig, np.sort_complex([-11.74 + 6.02j, -11.74 - 6.02j, -10.54,
                                                     -3.04 + 2.91j, -3.04 - 2.91j]), atol=0.01)
    assert pytest.approx(4.350, abs=1e-3) == design(BMW5, 12.0).KR0
    d = design(NOMINAL, 20.0)
    np.testing.assert_allclose(d.K0, [-0.031, -0.125, -0.200, -2.009, -0.763], atol=6e-4)
    assert pytest.approx(9.087, abs=1e-3) == d.KR0


@pytest.mark.parametrize("model", ["lag", "pade", "none"])
def test_design_is_stable_and_satisfies_lyapunov_across_the_grid(model):
    p = dataclasses.replace(NOMINAL, actuator_model=model,
                            actuator_time_constant=0.0 if model == "none" else 0.1)
    for v in np.arange(3.0, 40.1, 1.0):
        d = design(p, float(v))
        assert np.linalg.eigvals(d.Am).real.max() < 0, v
        residual = d.Am.T @ d.P + d.P @ d.Am + np.eye(len(d.B))
        assert np.abs(residual).max() < 1e-9
        np.testing.assert_allclose(d.Ce, d.B @ d.P)
        # Feedforward: zero steady-state ηe on constant curvature.
        x_ss = -np.linalg.solve(d.Am, d.Bm)
        assert abs(x_ss[2]) < 1e-9


def test_schedule_interpolates_between_grid_designs():
    sch = DesignSchedule(NOMINAL, 0.01)
    for v in (10.0, 15.0, 20.0):
        np.testing.assert_allclose(sch.at(v)["K0"], design(NOMINAL, v).K0, rtol=1e-9)
    mid = sch.at(15.25)["K0"]
    np.testing.assert_allclose(mid, 0.5 * (sch.at(15.0)["K0"] + sch.at(15.5)["K0"]))
    np.testing.assert_allclose(sch.at(100.0)["K0"], sch.at(40.0)["K0"])


_LATTICE_CTRL = Emrac(NOMINAL)


@given(vx=st.floats(0.0, 45.0))
def test_a_tick_uses_the_schedule_at_the_nearest_lattice_speed(vx):
    # At the first tick the reference model starts on the car (ye = 0) and nothing has
    # adapted, so the gains used are the design row's K0 exactly.
    ctrl, sch = _LATTICE_CTRL, _LATTICE_CTRL.schedule
    ctrl.reset()
    ctrl.step(emrac.Measurement(vx=vx, vy=0.1, yaw_rate=0.02))
    held = min(max(vx, 2.0), 40.0)
    nearest = 2.0 + emrac.adaptive.LATTICE_STEP * round((held - 2.0) / 0.01)
    assert abs(nearest - held) <= 0.5 * emrac.adaptive.LATTICE_STEP + 1e-12
    np.testing.assert_allclose(ctrl.K, sch.at(nearest)["K0"], rtol=1e-12, atol=1e-15)
    # Against the interpolation at vx itself: within half a step of the steepest slope.
    slope = np.abs(np.diff(sch.table[:, sch.sl_K0], axis=0) / 0.5).max(axis=0)
    assert np.all(np.abs(ctrl.K - sch.at(vx)["K0"])
                  <= 0.5 * emrac.adaptive.LATTICE_STEP * slope + 1e-12)
    # The bounds a trace is checked against are the ones this tick clamped to.
    upper, kr_bound = ctrl.bounds_along(np.array([vx]))
    grid_bounds = ctrl.gains.gain_bound * np.abs(sch.table[:, :sch.sl_KR0 + 1])
    expected = [np.interp(nearest, sch.speeds, column) for column in grid_bounds.T]
    np.testing.assert_allclose([*upper[0], kr_bound[0]], expected, rtol=1e-12)


@given(offset_ratio=st.floats(-0.05, 0.05), vx=st.floats(1, 40))
def test_planner_matches_the_exact_circle(offset_ratio, vx):
    planner = planner_for(NOMINAL)
    d = planner.lookahead_distance(vx)
    eta = offset_ratio * d
    exact = 2 * eta / (d * d + eta * eta)  # circle through the rear axle and the point
    got = planner.curvature(eta, vx)
    assert got == pytest.approx(exact, rel=0.01, abs=1e-15)
    assert LookAheadPlanner(LookAhead(exact=True), NOMINAL.lr, 1.0).curvature(eta, vx) == \
        pytest.approx(exact, rel=1e-12, abs=1e-15)


def test_planner_look_ahead_law_and_clip():
    planner = planner_for(NOMINAL)
    assert planner.distance_ahead_of_cg(5.0) == 6.0
    assert planner.distance_ahead_of_cg(20.0) == pytest.approx(12.0)
    assert planner.distance_ahead_of_cg(80.0) == 30.0
    assert planner.lookahead_distance(20.0) == pytest.approx(13.6)
    assert planner.curvature(100.0, 10.0) == pytest.approx(NOMINAL.max_curvature)
    assert planner.curvature(-100.0, 10.0) == pytest.approx(-NOMINAL.max_curvature)


@pytest.mark.parametrize("model", ["lag", "pade", "none"])
def test_nominal_plant_follows_the_reference_model(model):
    p = dataclasses.replace(NOMINAL, actuator_model=model,
                            actuator_time_constant=0.0 if model == "none" else 0.1)
    kappa, length = corner_profile(repeats=4)
    ctrl = Emrac(p)
    run = simulate(ctrl, p, planner_for(p), kappa, length / 15.0)
    xe = np.abs(run.records["xe"]).max(axis=0)
    assert xe[2] < 1e-3 and xe[3] < 1e-3  # ηe, Δψ model-following error (m, rad)
    assert np.abs(run.records["delta_K"]).max() < 1e-3  # gains stay at nominal
    assert run.records["KN"].max() < 1e-3
    assert np.abs(run.path_offset).max() < 0.3  # corner cutting of the look-ahead


MISMATCHED = dataclasses.replace(NOMINAL, cornering_stiffness_front=0.7 * 140e3,
                                 cornering_stiffness_rear=0.7 * 140e3,
                                 actuator_time_constant=1.25 * 0.1)


def _corner_peaks(run, n_corners, length):
    segment = (run.s // (length / n_corners)).astype(int)
    return np.array([np.abs(run.records["ye"][segment == i]).max() for i in range(n_corners)])


# The thesis's law, without the linear-range weight: on this plant (tyres 30 % softer
# than the model's) the weight would hold adaptation off (tests/test_adaptation.py).
UNWEIGHTED = emrac.AdaptationGains(linear_share_high=0.0)


def test_mismatched_plant_stays_stable_and_learns_from_corner_to_corner():
    n = 6
    kappa, length = corner_profile(repeats=n)
    ctrl = Emrac(NOMINAL, gains=UNWEIGHTED)
    run = simulate(ctrl, MISMATCHED, planner_for(NOMINAL), kappa, length / 15.0,
                   transport_delay_ticks=3)
    peaks = _corner_peaks(run, n, length)
    assert np.all(np.isfinite(peaks))
    assert peaks[1] < 0.9 * peaks[0]  # the first corner teaches the most
    assert np.all(np.diff(peaks) <= 1e-4)  # and the error never grows back
    assert np.abs(run.path_offset).max() < 0.4
    # Without adaptation the same corners leave a larger model-following error.
    frozen = simulate(Emrac(NOMINAL, adapt=False), MISMATCHED, planner_for(NOMINAL), kappa,
                      length / 15.0, transport_delay_ticks=3)
    assert _corner_peaks(frozen, n, length)[-1] > peaks[-1]


@pytest.mark.slow
def test_ten_thousand_seconds_keep_gains_bounded():
    kappa, length = corner_profile(repeats=6)
    ctrl = Emrac(NOMINAL, gains=UNWEIGHTED)
    run = simulate(ctrl, MISMATCHED, planner_for(NOMINAL), kappa, 10_000.0,
                   transport_delay_ticks=3, record_every=10)
    d = ctrl.schedule.at(15.0)
    bound = ctrl.gains.gain_bound * np.abs(d["K0"])
    assert np.all(np.abs(run.records["delta_K"]) <= bound + 1e-12)
    assert np.abs(run.records["delta_KR"]).max() <= ctrl.gains.gain_bound * abs(d["KR0"])
    assert np.abs(run.records["phi"]).max() <= 0.02
    assert run.records["KN"].max() <= 0.02
    late = run.t > 9_000
    assert np.abs(run.path_offset[late]).max() < 0.4  # still tracking at the end
    assert ctrl.gains_within_bounds(15.0)


def test_saturation_holds_output_and_rate_limits():
    p = dataclasses.replace(NOMINAL, steer_limit=0.05, steer_rate_limit=0.2)
    ctrl = Emrac(p)
    m = emrac.Measurement(vx=15.0, reference_curvature=0.2)
    outputs = [ctrl.step(m) for _ in range(200)]
    assert max(np.abs(outputs)) <= 0.05 + 1e-15
    assert np.abs(np.diff(outputs)).max() <= 0.2 * 0.01 + 1e-15
    assert ctrl.saturated


def test_adaptation_is_frozen_at_low_speed():
    ctrl = Emrac(NOMINAL)
    m = emrac.Measurement(vx=2.0, vy=0.1, yaw_rate=0.1, reference_curvature=0.01)
    for _ in range(100):
        ctrl.step(m)
    assert np.all(ctrl.delta_gain == 0) and ctrl.switching_gain == 0


def test_emrac_imports_without_mujoco():
    code = "import sys; sys.modules['mujoco'] = None; sys.modules['rerun'] = None; " \
           "import emrac, tracks; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_vehicle_params_are_validated():
    with pytest.raises(ValueError, match="mass"):
        VehicleParams(mass=-1)
    with pytest.raises(ValueError, match="actuator_model"):
        VehicleParams(actuator_model="magic")
    with pytest.raises(ValueError, match="actuator_time_constant"):
        VehicleParams(actuator_time_constant=0.0)
    assert math.isclose(VehicleParams().max_curvature, math.tan(0.5) / 2.8)


def test_record_matches_the_inspectable_state():
    ctrl = Emrac(NOMINAL)
    m = emrac.Measurement(vx=15.0, vy=0.02, yaw_rate=0.01, steering=0.005,
                          reference_curvature=0.004)
    for _ in range(20):
        ctrl.step(m)
    rec = ctrl.record()
    assert set(rec) == set(ctrl.record_shapes())
    np.testing.assert_allclose(rec["xe"], rec["xm"] - rec["x"])
    # The record's parts are the control law's own (unsaturated here): u = K·x + KR·κref
    # + φN, φN = KN·ye/(|ye| + ε), and the gains adapted (a swapped or stale one shows).
    assert not ctrl.saturated
    assert rec["u"] == pytest.approx(float(rec["K"] @ rec["x"]) + rec["KR"] * 0.004 +
                                     rec["phi"], rel=1e-12, abs=1e-15)
    eps = ctrl.gains.switching_width
    assert rec["phi"] == pytest.approx(rec["KN"] * rec["ye"] / (abs(rec["ye"]) + eps),
                                       rel=1e-12, abs=1e-18)
    assert rec["KN"] > 0 and np.abs(rec["delta_K"]).max() > 0
    width = sum(s[0] if s else 1 for s in ctrl.record_shapes().values())
    assert len(ctrl.record_row) == width


def test_gains_stay_within_the_bounds_of_the_current_speed_while_saturated():
    """While the output saturates the gains do not adapt, yet their bounds move with the
    speed: the clamp must follow the speed on those ticks too."""
    ctrl = Emrac(NOMINAL, gains=emrac.AdaptationGains(alpha=1e4))
    ctrl.reset()
    m = emrac.Measurement()
    m.vy, m.yaw_rate, m.steering = 0.01, 0.005, 0.0
    for vx in np.linspace(30.0, 29.0, 50):  # adapt hard: the gains reach their bounds
        m.vx, m.reference_curvature = float(vx), 0.0
        ctrl.step(m)
    assert np.any(np.abs(ctrl.delta_gain) > 0)
    for vx in np.linspace(29.0, 8.0, 400):  # then saturate while slowing down
        m.vx, m.reference_curvature = float(vx), 1.0
        ctrl.step(m)
        assert ctrl.saturated
        assert ctrl.gains_within_bounds(float(vx)), vx


# -- the compiled tick (emrac/_law.c) against the Python one ---------------------------------

def _bits(values) -> bytes:
    """Exact float bits (−0.0 and NaN included), for comparing two ticks' outputs."""
    return np.asarray(values, dtype=np.float64).tobytes()


def _state_of(ctrl: Emrac) -> bytes:
    scalars = [getattr(ctrl, name) for name in (
        "ye", "u", "delta_reference_gain", "reference_gain", "switching_gain", "switching",
        "reference_curvature", "linear_share", "linear_weight", "switching_weight")]
    return _bits([*scalars, float(ctrl.saturated), *ctrl.x, *ctrl.xm, *ctrl.K,
                  *ctrl.delta_gain])


# vx, vy, rz, δ, κref: slow and fast, mostly within the rate limit (saturation freezes
# the adaptation), now and then beyond it
_TICK = st.tuples(st.floats(-2.0, 40.0), st.floats(-0.5, 0.5), st.floats(-0.3, 0.3),
                  st.floats(-0.08, 0.08), st.one_of(st.floats(-0.01, 0.01),
                                                    st.floats(-0.3, 0.3)))


@settings(deadline=None, max_examples=150)  # the first design per actuator takes a while
@example(ticks=[(5.0, -0.0, -0.0, -0.0, -0.0)], actuator="lag", adapt=True,
         shares=(0.8, 0.9, 1.6, 1.8), alpha=0.0, vn=0.0)  # zero sums: their signs
@given(st.lists(_TICK, min_size=1, max_size=60),
       st.sampled_from(["lag", "pade", "none"]), st.booleans(),
       st.sampled_from([(0.8, 0.9, 1.6, 1.8), (0.8, 0.9, 1.6, 0.0), (0.0, 0.0, 1.6, 1.8)]),
       st.floats(0.0, 1e4), st.floats(0.0, 40.0))
def test_the_compiled_tick_is_the_python_tick_bit_for_bit(ticks, actuator, adapt, shares,
                                                           alpha, vn):
    """Any measurements (slow, saturating, swerving), any actuator model, adaptation on or
    off, the weighting and its upper side on or off, any rate and normalisation: the same
    command, record row and state each tick."""
    low, high, falloff, ceiling = shares
    params = dataclasses.replace(NOMINAL, actuator_model=actuator,
                                 actuator_time_constant=0.0 if actuator == "none" else 0.1)
    gains = emrac.AdaptationGains(alpha=alpha, switching_rate=alpha * 0.02,
                                  linear_share_low=low, linear_share_high=high,
                                  switching_share_falloff=falloff,
                                  switching_share_ceiling=ceiling, normalised_speed=vn,
                                  linear_share_min_accel=0.01)
    compiled = Emrac(params, gains=gains, adapt=adapt)
    python = Emrac(params, gains=gains, adapt=adapt, compiled=False)
    assert compiled._tick is not None and python._tick is None
    m = emrac.Measurement()
    # each tick repeated: a steady stretch lets the command catch up and the gains move
    for vx, vy, r, steering, kappa in [t for t in ticks for _ in range(10)]:
        m.vx, m.vy, m.yaw_rate, m.steering, m.reference_curvature = vx, vy, r, steering, kappa
        assert _bits([compiled.step(m)]) == _bits([python.step(m)])
        assert _bits(compiled.record_row) == _bits(python.record_row)
        assert _state_of(compiled) == _state_of(python)
    compiled.reset()
    python.reset()
    assert _state_of(compiled) == _state_of(python)


@pytest.mark.parametrize("stiffness", [0.5, 2.0])
def test_the_compiled_tick_follows_a_plant_off_the_model_as_the_python_tick_does(stiffness):
    """A linear plant half as stiff (w below 1) and twice as stiff (ρ past the switching
    action's ceiling) as the model: the same records, bit for bit."""
    from linear_plant import simulate

    plant = dataclasses.replace(NOMINAL,
                                cornering_stiffness_front=stiffness * 140e3,
                                cornering_stiffness_rear=stiffness * 140e3)
    kappa, length = corner_profile(repeats=1)
    runs = [simulate(Emrac(NOMINAL, compiled=compiled), plant, planner_for(NOMINAL), kappa,
                     length / 15.0, transport_delay_ticks=3) for compiled in (True, False)]
    share = runs[1].records["linear_share"]
    assert (share.min() < 0.85) if stiffness < 1 else (share.max() > 1.8)  # the branch hit
    for name, values in runs[1].records.items():
        assert _bits(runs[0].records[name]) == _bits(values), name


def test_the_compiled_tick_drives_the_car_as_the_python_tick_does():
    """On the car at its limit (the linear-share weight and saturation at work): the same
    trace, bit for bit."""
    from sim.experiment.closed_loop import Experiment, run
    from sim.experiment.scenario import load_scenario

    traces = []
    for compiled in (True, False):
        exp = Experiment.build(load_scenario("gaydon-limit"))
        if not compiled:
            exp.controller = Emrac(exp.controller.params, exp.controller.period,
                                   exp.controller.gains, exp.controller.weights,
                                   compiled=False)
        assert (exp.controller._tick is not None) == compiled
        trace = run(exp, max_ticks=3000).trace
        traces.append(trace.scalars[:trace.ticks].tobytes() +
                      trace.controller_rows[:trace.ticks].tobytes())
    assert traces[0] == traces[1]


def test_a_compiled_controller_pickles_mid_run_and_goes_on_alike():
    import pickle

    ctrl = Emrac(NOMINAL)
    m = emrac.Measurement(vx=15.0, vy=0.02, yaw_rate=0.01, steering=0.005,
                          reference_curvature=0.004)
    for _ in range(200):
        ctrl.step(m)
    copy = pickle.loads(pickle.dumps(ctrl))
    assert copy._tick is not None and _state_of(copy) == _state_of(ctrl)
    m.reference_curvature = -0.01
    for _ in range(50):
        assert _bits([copy.step(m)]) == _bits([ctrl.step(m)])
    assert _state_of(copy) == _state_of(ctrl)


def _linear_share_pair(**gains) -> tuple[Emrac, Emrac]:
    g = emrac.AdaptationGains(**gains)
    return Emrac(NOMINAL, gains=g), Emrac(NOMINAL, gains=g, compiled=False)


@pytest.mark.parametrize("min_accel", [0.0, 1e-3, 0.5])
def test_the_compiled_tick_judges_the_linear_share_at_any_threshold_as_python(min_accel):
    """Straight running (⟨ay,lin⟩ = 0 exactly) then a corner: with the threshold at 0 the
    Python divides by zero, and the compiled tick raises the same error at the same point
    of the tick (the state changed alike up to it); above 0 both keep w and go on."""
    pair = _linear_share_pair(linear_share_min_accel=min_accel)
    m = emrac.Measurement(vx=20.0)
    outcomes = []
    for ctrl in pair:
        errors = []
        for k in range(40):
            m.vy, m.yaw_rate, m.steering = (0.0, 0.0, 0.0) if k < 20 else (0.01, 0.05, 0.02)
            m.reference_curvature = 0.0 if k < 20 else 0.002
            try:
                ctrl.step(m)
            except ZeroDivisionError:
                errors.append(k)
        outcomes.append((errors, _state_of(ctrl)))
    assert outcomes[0] == outcomes[1]
    assert outcomes[0][0] == (list(range(1, 20)) if min_accel == 0.0 else [])


def test_the_compiled_tick_refuses_an_infinite_speed_as_python():
    for ctrl in _linear_share_pair():
        with pytest.raises(OverflowError):
            ctrl.step(emrac.Measurement(vx=math.inf))
        assert ctrl.u == 0.0 and not ctrl.x.any()  # refused before the tick changed


def test_the_compiled_tick_is_never_left_half_built():
    """A Tick made without __init__ refuses to step; a failed __init__ or load leaves a
    working tick as it was."""
    from emrac import _law

    with pytest.raises(ValueError, match="no lattice"):
        _law.Tick.__new__(_law.Tick).step(10.0, 0.0, 0.0, 0.0, 0.0)
    compiled, python = _linear_share_pair()
    m = emrac.Measurement(vx=15.0, vy=0.02, yaw_rate=0.01, reference_curvature=0.004)
    for _ in range(30):
        compiled.step(m), python.step(m)
    tick = compiled._tick
    with pytest.raises(TypeError):
        tick.__init__(np.zeros((3, 2), dtype=np.float32), compiled.n,
                      compiled._law_constants())
    with pytest.raises(ValueError):
        tick.__init__(np.zeros((3, 2)), compiled.n, compiled._law_constants()[:-1])
    saved = tick.state()
    with pytest.raises(TypeError):
        tick.load([*saved[:-1], "not a number"])
    assert tick.state() == saved
    for _ in range(30):
        assert _bits([compiled.step(m)]) == _bits([python.step(m)])


def test_a_pickled_controller_rebuilds_its_lattice_rather_than_carrying_it():
    import pickle

    ctrl = Emrac(NOMINAL)
    assert len(pickle.dumps(ctrl)) < 200_000  # the lattice alone is megabytes
    python = pickle.loads(pickle.dumps(Emrac(NOMINAL, compiled=False)))
    assert python._tick is None and python._rows is ctrl._rows
