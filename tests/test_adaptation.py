"""Tests that fail when adaptation breaks: each term of the adaptive law, the bounds, the
plant's steering delay, and a case beyond the model where adaptation keeps the car on the
road. Each was checked by breaking the code on purpose (the closing notes say how)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from linear_plant import corner_profile, simulate

import sim
from emrac import AdaptationGains, Emrac, LookAhead, LookAheadPlanner, Measurement, VehicleParams

NOMINAL = VehicleParams()
# The controller's model is 30 % too stiff and its actuator 25 % too fast, behind a
# 30 ms transport delay: a plant that leaves the model, where adaptation has work to do.
MISMATCHED = dataclasses.replace(NOMINAL, cornering_stiffness_front=0.7 * 140e3,
                                 cornering_stiffness_rear=0.7 * 140e3,
                                 actuator_time_constant=1.25 * 0.1)


# The law's terms are tested on the linear plant with the linear-range weight off: the
# mismatched model's tyres deliver 70 % of its force, which the weight cannot tell from
# saturating tyres (it would turn adaptation off; tested below on its own).
def law(**gains) -> AdaptationGains:
    return AdaptationGains(linear_share_high=0.0, **gains)


def _planner():
    return LookAheadPlanner(LookAhead(), NOMINAL.lr, NOMINAL.max_curvature)


def _corners(gains: AdaptationGains, repeats: int = 6):
    kappa, length = corner_profile(repeats=repeats)
    ctrl = Emrac(NOMINAL, gains=gains)
    run = simulate(ctrl, MISMATCHED, _planner(), kappa, length / 15.0,
                   transport_delay_ticks=3)
    return ctrl, run


def _ye(run) -> tuple[float, float]:
    ye = run.records["ye"]
    return float(np.abs(ye).max()), float(np.sqrt(np.mean(ye ** 2)))


def test_sigma_modification_bounds_the_gains_under_a_persistent_disturbance():
    """A constant side acceleration on a straight road: a steady error that holds no
    information about the model. σ-modification lets the gains settle; without it they
    integrate the error until their clamp stops them."""
    results = {}
    for leakage in (0.05, 0.0):
        ctrl = Emrac(NOMINAL, gains=law(leakage=leakage))
        run = simulate(ctrl, NOMINAL, _planner(), lambda s: 0.0, 400.0,
                       side_acceleration=0.5, record_every=100)
        results[leakage] = (ctrl, np.abs(run.records["delta_K"]).max(axis=1))
    ctrl, with_sigma = results[0.05]
    bound = ctrl.gains.gain_bound * np.abs(ctrl.schedule.at(15.0)["K0"])
    half = len(with_sigma) // 2
    assert with_sigma.max() < 0.5 * bound[0]  # bounded, well inside the clamp
    assert with_sigma[half:].max() - with_sigma[:half].max() < 1e-4  # and settled
    _, without = results[0.0]
    assert without.max() >= 0.99 * bound[0]  # drifted to the clamp (vy's gain)
    assert without.max() > 3 * with_sigma.max()


def test_the_proportional_term_beta_cuts_the_model_following_error():
    """β·ye acts at once, before the integral has moved: at α = 10 (β = 1) it cuts the
    RMS model-following error by more than 5 %."""
    _, with_beta = _corners(law(alpha=10.0, beta_ratio=0.1))
    _, without = _corners(law(alpha=10.0, beta_ratio=0.0))
    assert _ye(with_beta)[1] < 0.95 * _ye(without)[1]


def test_the_switching_action_cuts_the_peak_error():
    _, switching = _corners(law())
    _, none = _corners(law(switching_rate=0.0))
    assert switching.records["KN"].max() > 1e-3  # it acted
    assert _ye(switching)[0] < 0.9 * _ye(none)[0]


def test_the_gain_clamps_and_the_switching_cap_hold_when_driven_to_them():
    """A hundredfold adaptation rate and switching rate drive ΔK, ΔKR and KN onto their
    bounds; they must sit on them, never past."""
    ctrl, run = _corners(law(alpha=100.0, switching_rate=5.0), repeats=2)
    d = ctrl.schedule.at(15.0)
    bound = ctrl.gains.gain_bound * np.abs(d["K0"])
    dk = np.abs(run.records["delta_K"])
    assert np.all(dk <= bound + 1e-12)
    assert np.any(np.isclose(dk, bound, rtol=0, atol=1e-12))  # some gain reached its clamp
    kr_bound = ctrl.gains.gain_bound * abs(d["KR0"])
    assert np.abs(run.records["delta_KR"]).max() <= kr_bound + 1e-12
    kn = run.records["KN"]
    cap = ctrl.gains.switching_gain_max
    assert kn.max() == pytest.approx(cap, abs=1e-15) and kn.min() >= 0.0
    assert np.abs(run.records["phi"]).max() <= cap


def test_the_plants_steering_delay_moves_the_lateral_error():
    """ηe max over Gaydon's first corner: 60 ms of delay against none (the lag kept)."""
    delayed = sim.run("gaydon", {"simulation.time_limit": 70.0})
    prompt = sim.run("gaydon", {"simulation.time_limit": 70.0, "steering.delay": 0.0})
    a, b = delayed.metrics["lateral_error_max_m"], prompt.metrics["lateral_error_max_m"]
    assert a > 1.1 * b, (a, b)


def test_beyond_the_model_adaptation_keeps_the_car_on_the_road():
    """beyond-delay: 90 ms of steering delay the model does not have. EMRAC finishes;
    its own design without adaptation (lqr) spins."""
    emrac = sim.run("beyond-delay")
    lqr = sim.run("beyond-delay", controller="lqr")
    assert emrac.status == "finished" and emrac.metrics["cross_track_rms_m"] < 0.05
    assert lqr.status in ("spun", "left_road")
    assert lqr.metrics["failure_distance_m"] < 0.5 * emrac.metrics["distance_m"]


@pytest.fixture(scope="module")
def slow_lag():
    return sim.run("beyond-slow-lag")


@pytest.mark.parametrize("change", [{"adaptation.switching_rate": 0.0},
                                    {"adaptation.leakage": 0.0}, "lqr"])
def test_on_a_slow_actuator_the_switching_action_and_sigma_are_needed(slow_lag, change):
    """beyond-slow-lag (0.11 s of lag against 0.04 nominal): EMRAC finishes; without its
    switching action or σ-modification, or without adaptation at all, the car spins."""
    assert slow_lag.status == "finished" and slow_lag.metrics["cross_track_rms_m"] < 0.05
    if change == "lqr":
        broken = sim.run("beyond-slow-lag", controller="lqr")
    else:
        broken = sim.run("beyond-slow-lag", change)
    assert broken.status in ("spun", "left_road"), (change, broken.status)


def test_the_linear_weight_reads_the_share_of_the_models_force():
    """On the linear plant the weight sees what share of the model's lateral acceleration
    the car delivers: the model's own tyres (ρ ≈ 1) adapt at full weight, tyres 30 %
    softer than the model's (ρ ≈ 0.7) not at all, and there the gains stay at the design
    while the unweighted law moves them."""
    kappa, length = corner_profile(repeats=2)

    def drive(plant, gains):
        ctrl = Emrac(NOMINAL, gains=gains)
        return simulate(ctrl, plant, _planner(), kappa, length / 15.0,
                        transport_delay_ticks=3)

    same = drive(NOMINAL, AdaptationGains())
    cornering = np.abs(same.records["linear_share"] - 1.0) > 1e-12  # since first judged
    assert cornering.mean() > 0.3
    share = same.records["linear_share"][cornering]
    assert share.min() > 0.95 and share.max() < 1.05
    assert same.records["linear_weight"].min() == 1.0
    softer = drive(MISMATCHED, AdaptationGains())
    share = softer.records["linear_share"][cornering]
    assert 0.6 < np.median(share) < 0.8
    assert softer.records["linear_weight"][cornering].max() == 0.0
    # What moved them is the first corner's entry, before ⟨ay,lin⟩ was large enough to
    # judge (w starts at 1).
    weighted = np.abs(softer.records["delta_K"]).max()
    unweighted = np.abs(drive(MISMATCHED, law()).records["delta_K"]).max()
    assert weighted < 0.2 * unweighted, (weighted, unweighted)


@pytest.mark.parametrize("scenario", ["beyond-grip", "beyond-stiffness"])
def test_where_the_tyres_leave_the_model_emrac_does_no_worse_than_its_design(scenario):
    """The slide on μ 0.3 and a model twice as stiff as the car: the thesis's law leaves
    the road or spins in both while its own design (lqr) finishes; weighted by the linear
    share, EMRAC finishes within 5 % of the design's ηxt RMS."""
    weighted = sim.run(scenario)
    lqr = sim.run(scenario, controller="lqr")
    thesis = sim.run(scenario, {"adaptation.linear_share_high": 0.0})
    assert lqr.status == "finished"
    assert weighted.status == "finished"
    assert weighted.metrics["cross_track_rms_m"] <= 1.05 * lqr.metrics["cross_track_rms_m"]
    assert thesis.status in ("spun", "left_road")
    assert min(weighted.trace["ctrl_linear_weight"].to_pylist()) == 0.0  # it did act


@pytest.mark.parametrize("strong", [{"adaptation.beta_ratio": 1.0},
                                    {"adaptation.switching_rate": 1.0}])
def test_the_linear_weight_covers_the_proportional_term_and_the_switching_action(strong):
    """β·ye acts at once and KN grows with |ye|, so both are weighted too: with β ten
    times its default, or αN fifty times, the slide on μ 0.3 still finishes (with either
    term unweighted it does not)."""
    result = sim.run("beyond-grip", strong)
    assert result.status == "finished", result.status


# The plant twice as stiff as the model (both axles; the linear plant has no peak force).
STIFFER = dataclasses.replace(NOMINAL, cornering_stiffness_front=2.0 * 140e3,
                              cornering_stiffness_rear=2.0 * 140e3)


def test_the_switching_action_closes_where_the_car_delivers_far_more_than_the_model():
    """Tyres twice as stiff as the model's deliver about twice its lateral acceleration
    (ρ ≈ 2): past ``switching_share_ceiling`` the switching action's weight is 0 in the
    corners and its gain leaks to 0, where without the upper side it adapts; the integral
    law keeps adapting (w = 1) and moves the gains as much either way."""
    kappa, length = corner_profile(repeats=2)

    def drive(gains):
        ctrl = Emrac(NOMINAL, gains=gains)
        run = simulate(ctrl, STIFFER, _planner(), kappa, length / 15.0,
                       transport_delay_ticks=3)
        return ctrl, run

    ctrl, closed = drive(AdaptationGains())
    judged = np.abs(closed.records["linear_share"] - 1.0) > 1e-12
    assert judged.mean() > 0.3
    share = closed.records["linear_share"][judged]
    assert 1.8 < np.median(share) < 2.2, np.median(share)
    assert np.all(closed.records["linear_weight"][judged] == 1.0)  # α and β adapt
    assert ctrl.switching_weight == 0.0
    _, open_ = drive(AdaptationGains(switching_share_ceiling=0.0))
    # Over the second corner: the first corner's entry moved them before ρ was judged.
    half = len(closed.records["delta_K"]) // 2
    assert closed.records["KN"][half:].max() < 1e-6  # leaked away, held at 0
    assert open_.records["KN"][half:].max() > 1e-4
    weighted = np.abs(closed.records["delta_K"][half:]).max()
    unweighted = np.abs(open_.records["delta_K"][half:]).max()
    assert 0.8 < weighted / unweighted < 1.25, (weighted, unweighted)


def test_above_the_normalised_speed_the_rates_are_scaled_by_the_error_outputs_norm():
    """One adaptive step from the same state: up to vn (26 m/s) the normalised law is the
    law without normalisation bit for bit; at 40 m/s its steps in ΔK, ΔKR and KN are
    ‖Ce(vn)‖/‖Ce(40)‖ ≈ 0.23 of those."""
    vn = AdaptationGains().normalised_speed

    def first_step(vx: float, normalised_speed: float):
        ctrl = Emrac(NOMINAL, gains=AdaptationGains(normalised_speed=normalised_speed))
        m = Measurement()
        m.vx, m.reference_curvature = vx, 0.0002
        ctrl.step(m)  # the reference model starts where the car is
        m.vy, m.yaw_rate = 0.002, 0.001
        ctrl.step(m)
        assert not ctrl.saturated  # (saturation freezes adaptation)
        return np.array([*ctrl.delta_gain, ctrl.delta_reference_gain, ctrl.switching_gain])

    for vx in (15.0, vn):
        assert np.array_equal(first_step(vx, vn), first_step(vx, 0.0))
    ctrl = Emrac(NOMINAL)
    ratio = (np.linalg.norm(ctrl.schedule.at(vn)["Ce"])
             / np.linalg.norm(ctrl.schedule.at(40.0)["Ce"]))
    assert 0.15 < ratio < 0.25
    normalised, plain = first_step(40.0, vn), first_step(40.0, 0.0)
    assert np.count_nonzero(plain) >= 4  # ΔK of vy, rz and Δψ, ΔKR, KN (ηe, δa are 0)
    np.testing.assert_allclose(normalised, ratio * plain, rtol=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["beyond-stiff-tyres", "beyond-top-speed"])
def test_where_the_car_is_stiffer_than_its_model_or_fast_emrac_does_no_worse_than_lqr(
        scenario):
    """Tyres twice as stiff as the model's (LKY 2), and Brands Hatch at up to 40 m/s with
    all of μ·g: the law without the switching action's upper weight, or without
    normalisation, spun in these;
    EMRAC finishes within 5 % of its design's ηxt RMS."""
    emrac = sim.run(scenario)
    lqr = sim.run(scenario, controller="lqr")
    assert lqr.status == "finished"
    assert emrac.status == "finished", emrac.status
    assert emrac.metrics["cross_track_rms_m"] <= 1.05 * lqr.metrics["cross_track_rms_m"]
