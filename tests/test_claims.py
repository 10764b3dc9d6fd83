"""The two unheld claims' experiments: the look-ahead point's direction (the planner
option ``lookahead.direction``) and the claims' figures that say what decides each claim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from emrac import LookAhead, LookAheadPlanner, VehicleParams
from sim.studies.claims import EXPERIMENTS, ExperimentRun, decisions, explain
from sim.studies.reproduction import (
    Claim,
    claims,
    corners,
    cuts_corners,
    falls,
    model_error_rms,
    peak_ratios,
    rear_slip_lead,
    right_corner_sides,
)

NOMINAL = VehicleParams()
LR = NOMINAL.lr


def planner(direction: str, exact: bool = False, tau: float = 0.0) -> LookAheadPlanner:
    return LookAheadPlanner(LookAhead(direction=direction, exact=exact,
                                      slip_time_constant=tau), LR, 1.0)


def _circle_offset(px: float, py: float, heading: float, radius: float) -> float:
    """The path's offset from (px, py) along the lateral axis of ``heading``, for the
    circle of ``radius`` about the origin: the nearer crossing, positive to the left."""
    nx, ny = -math.sin(heading), math.cos(heading)
    b = px * nx + py * ny
    c = px * px + py * py - radius * radius
    roots = (-b - math.sqrt(b * b - c), -b + math.sqrt(b * b - c))
    return min(roots, key=abs)


def _crabbing_car(slip: float, speed: float = 15.0, yaw_rate: float = 0.0):
    """Body velocities of a car whose rear axle moves along +x while its body is yawed
    by ``slip`` (rad): the rear axle's course is ψ − slip = 0."""
    vx, vy_rear = speed * math.cos(slip), -speed * math.sin(slip)
    return vx, vy_rear + LR * yaw_rate


@pytest.mark.parametrize("slip", [0.01, -0.02])
def test_the_rear_axle_point_lies_on_a_straight_path_the_body_axis_point_misses(slip):
    """A car crabbing along the x axis (rear slip, no yaw rate): the point dla ahead of
    the rear axle along its velocity is on the path; on the body axis it is dla·sin(slip)
    off it, which the planner reads as a curvature that is not there."""
    vx, vy = _crabbing_car(slip)
    yaw = slip
    cg_x, cg_y = LR * math.cos(yaw), LR * math.sin(yaw)  # the rear axle at the origin
    xi = 10.0
    x, y, heading = planner("rear-axle").point(cg_x, cg_y, yaw, vx, vy, 0.0, xi)
    assert heading == pytest.approx(0.0, abs=1e-15)
    assert y == pytest.approx(0.0, abs=1e-12) and x == pytest.approx(LR + xi, rel=1e-12)
    bx, by, bheading = planner("body").point(cg_x, cg_y, yaw, vx, vy, 0.0, xi)
    assert bheading == yaw
    assert by == pytest.approx((LR + xi) * math.sin(slip), rel=1e-12)


@pytest.mark.parametrize("radius,direction", [(150.0, -1), (60.0, 1)])
def test_the_rear_axle_point_gives_the_circle_s_curvature_under_rear_slip(radius, direction):
    """The rear axle on a circle, moving along its tangent, the body turned inward by a
    rear slip αr: along the rear axle's velocity κref is the circle's curvature (exactly,
    with the pure-pursuit form); along the body axis it falls short by about 2·αr/dla."""
    alpha_r, speed, xi = 0.01, 15.0, 9.0
    kappa = direction / radius
    # the rear axle at the circle's bottom, moving along +x; the circle's centre above
    # (left-hand, kappa > 0) or below it
    cx, cy = 0.0, 1.0 / kappa
    rear_x, rear_y = 0.0, 0.0
    yaw = math.copysign(alpha_r, kappa)  # the body axis points inside the turn
    yaw_rate = speed * kappa
    vx, vy = _crabbing_car(yaw, speed, yaw_rate)
    cg_x, cg_y = rear_x + LR * math.cos(yaw), rear_y + LR * math.sin(yaw)
    d = LR + xi

    def kappa_ref(p: LookAheadPlanner) -> float:
        x, y, heading = p.point(cg_x, cg_y, yaw, vx, vy, yaw_rate, xi)
        eta = _circle_offset(x - cx, y - cy, heading, radius)
        return p.curvature(eta, vx, xi)

    assert kappa_ref(planner("rear-axle", exact=True)) == pytest.approx(kappa, rel=1e-9)
    assert kappa_ref(planner("rear-axle")) == pytest.approx(kappa, rel=0.02)
    short = kappa - kappa_ref(planner("body", exact=True))
    assert short == pytest.approx(math.copysign(2 * alpha_r / d, kappa), rel=0.05)


def test_the_slip_filter_follows_a_step_with_its_time_constant():
    p = LookAheadPlanner(LookAhead(direction="rear-axle", slip_time_constant=0.5), LR, 1.0,
                         period=0.01)
    slip = 0.02
    vx, vy = _crabbing_car(slip)
    headings = [p.point(0.0, 0.0, 0.0, vx, vy, 0.0, 10.0)[2] for _ in range(50)]
    course = -slip  # the rear axle's course from the body axis
    blend = 0.01 / 0.5
    assert headings[0] == pytest.approx(blend * course, rel=1e-12)
    assert headings[-1] == pytest.approx(course * (1 - (1 - blend) ** 50), rel=1e-12)
    p.reset()
    assert p.point(0.0, 0.0, 0.0, vx, vy, 0.0, 10.0)[2] == pytest.approx(blend * course)
    # a standing start has no course: the body axis
    assert planner("rear-axle").point(0.0, 0.0, 0.3, 0.5, 0.4, 0.0, 6.0)[2] == 0.3


def test_the_velocity_point_lies_along_the_cg_course():
    vx, vy, xi = 12.0, 0.3, 8.0
    x, y, heading = planner("velocity").point(1.0, 2.0, 0.2, vx, vy, 0.5, xi)
    assert heading == pytest.approx(0.2 + math.atan(vy / vx), rel=1e-12)
    assert (x - 1.0, y - 2.0) == pytest.approx((xi * math.cos(heading),
                                                xi * math.sin(heading)), rel=1e-12)


def test_a_bad_direction_names_the_field():
    with pytest.raises(ValueError, match="^direction must be one of body, velocity"):
        LookAhead(direction="ahead")
    with pytest.raises(ValueError, match="^slip_time_constant"):
        LookAhead(slip_time_constant=-1.0)


def test_the_rear_axle_look_ahead_cuts_into_gaydon_s_first_corner():
    """The closed loop on the first 40 s of gaydon (the first right-hander's entry): on
    the body axis the car enters it wide (ηxt < 0), along the rear axle's velocity it
    cuts in (ηxt > 0)."""
    import sim

    entry = {}
    for direction in ("body", "rear-axle"):
        r = sim.run("gaydon", overrides={"simulation.time_limit": 40.0,
                                         "lookahead.direction": direction})
        c = {k: np.asarray(r.trace[k]) for k in ("kappa_des", "cross_track_error")}
        first = corners(c, 0.01)[0]
        assert first.direction == -1
        entry[direction] = float(np.mean(c["cross_track_error"][first.thirds()[0]]))
    assert entry["body"] < -0.03
    assert entry["rear-axle"] > 0.0


# -- the claims' figures ------------------------------------------------------------------

def _corner_run(peaks, n_per=600, gap=200, period=0.01, right=True, xt=(0.0, 0.0),
                model_errors=None):
    """A synthetic run of len(peaks) corners, each with ηe peaking at the given value;
    ηxt ``xt`` (entry, exit) in each corner."""
    kappa, eta, cross, error = [], [], [], []
    for i, p in enumerate(peaks):
        kappa += [0.0] * gap + [(-0.01 if right else 0.01)] * n_per
        eta += [0.0] * gap + list(p * np.sin(np.linspace(0, np.pi, n_per)))
        third = n_per // 3
        cross += [0.0] * gap + [xt[0]] * third + [0.0] * (n_per - 2 * third) + [xt[1]] * third
        e = model_errors[i] if model_errors else 0.0
        error += [0.0] * gap + [e] * n_per
    n = len(kappa)
    return {"time": np.arange(n) * period, "kappa_des": np.array(kappa),
            "ctrl_x_2": np.array(eta), "cross_track_error": np.array(cross),
            "ctrl_xe_2": np.array(error), "steer_applied": 2.8 * np.array(kappa),
            "ctrl_phi": np.array(eta) * 0.01, "vx": np.full(n, 15.0),
            "vy": np.zeros(n), "yaw_rate": np.zeros(n)}


def test_peak_ratios_cancel_the_corners_severity():
    severity = [0.008, 0.0075, 0.011, 0.007]  # as gaydon's: not falling
    adaptive = _corner_run([s * r for s, r in zip(severity, [0.9, 0.7, 0.6, 0.4],
                                                  strict=True)])
    fixed = _corner_run(severity)
    ratios = peak_ratios(adaptive, fixed, 0.01)
    assert ratios == pytest.approx([0.9, 0.7, 0.6, 0.4], rel=1e-9)
    assert falls(ratios) and not falls(severity)
    assert peak_ratios(adaptive, _corner_run(severity[:3]), 0.01) == []  # other corners


def test_right_corner_sides_and_the_slip_lead():
    c = _corner_run([0.01, 0.01], xt=(0.02, -0.03))
    assert right_corner_sides(c, 0.01) == [pytest.approx((0.02, -0.03))] * 2
    assert cuts_corners(right_corner_sides(c, 0.01))
    assert not cuts_corners(right_corner_sides(_corner_run([0.01], xt=(-0.02, -0.03)), 0.01))
    # a rear slip atan((vy − lr·rz)/vx) of 0.01 rad and dla 10 m: 0.1 m
    c["vy"] = np.full(len(c["vx"]), 0.15 + LR * 0.05)
    c["yaw_rate"] = np.full(len(c["vx"]), 0.05)
    lead = rear_slip_lead(c, 0.01, LR, lambda vx: np.full_like(vx, 10.0))
    assert [a for a, _ in lead] == pytest.approx([10 * math.atan(0.01)] * 2, rel=1e-9)
    assert model_error_rms(_corner_run([0.01, 0.01], model_errors=[0.003, 0.002]),
                           0.01) == pytest.approx([0.003, 0.002])


def _experiments(ratios_heavy, lead_slip=0.008):
    """Synthetic experiments with known figures: gaydon's severity, EMRAC = LQR on the
    shipped plant, ``ratios_heavy`` with the heavy model."""
    severity = [0.008, 0.0075, 0.011, 0.007]
    base = _corner_run(severity, xt=(-0.07, -0.08))
    base["vy"] = np.full(len(base["vx"]), 15.0 * math.tan(lead_slip))
    runs = {"gaydon": base, "lqr": _corner_run(severity),
            "heavy-model": _corner_run([3 * s * r for s, r in zip(severity, ratios_heavy,
                                                                   strict=True)]),
            "heavy-model-lqr": _corner_run([3 * s for s in severity]),
            "heavier-model": _corner_run([0.05, 0.04, 0.039, 0.026]),
            "heavier-model-lqr": _corner_run([0.07]),
            "rear-axle": _corner_run(severity, xt=(0.006, -0.004)),
            "velocity": _corner_run(severity, xt=(-0.1, -0.1)),
            "stiff-tyres-lqr": _corner_run(severity, xt=(-0.03, -0.04))}
    out = {}
    for spec in EXPERIMENTS:
        status = "spun" if spec.name == "heavier-model-lqr" else "finished"
        out[spec.name] = ExperimentRun(spec, runs[spec.name], 0.01, status, LR,
                                       lambda vx: np.full_like(vx, 10.0))
    return out


def test_what_decides_the_falling_peaks_is_the_ratio_to_lqr():
    cells = decisions(_experiments([0.73, 0.58, 0.60, 0.41]))
    cell = cells["its peak falls corner to corner"]
    assert "per corner 1.000, 1.000, 1.000, 1.000 on the shipped plant" in cell
    assert "0.730, 0.580, 0.600, 0.410 with the mass ×1.5" in cell
    assert "falling overall; rising into corner 3" in cell
    assert "EMRAC's own peaks 0.0500, 0.0400, 0.0390, 0.0260 m (fall; LQR spun)" in cell
    assert "(falling)" in decisions(_experiments([0.9, 0.7, 0.6, 0.4]))[
        "its peak falls corner to corner"]


def test_what_decides_the_corner_cutting_is_the_look_ahead_line():
    cell = decisions(_experiments([1, 1, 1, 1], lead_slip=0.008))[
        "the look-ahead cuts corners: ηxt > 0 entering a right-hand corner, < 0 leaving it"]
    # |αr|·dla with vy = vx·tan(0.008), no yaw rate, dla 10 m: 0.080 m in each corner
    assert "|αr|·dla 0.080, 0.080, 0.080, 0.080 m inside the path" in cell
    assert "entry / exit +0.006 / -0.004; +0.006 / -0.004; +0.006 / -0.004; " \
           "+0.006 / -0.004 m (cuts every right-hand corner)" in cell


def test_every_claim_gets_what_decides_it():
    c = _corner_run([0.008, 0.0075, 0.011, 0.007], xt=(-0.07, -0.08))
    cases = {"gaydon-no-actuator": c, "gaydon": c, "gaydon-slow-actuator": c}
    table = explain(claims(c, 0.01, cases), _experiments([0.73, 0.58, 0.60, 0.41]), cases)
    assert len(table) == 7 and all(row.decides for row in table)
    robust = explain(claims(c, 0.01), _experiments([0.73, 0.58, 0.60, 0.41]))[5]
    assert robust.claim.startswith("the three actuator cases")
    assert "emrac-sim robustness" in robust.decides  # without their runs: how to make them
    missing = explain([Claim("x", "y", True)], None)
    assert "emrac-sim report --experiments" in missing[0].decides


@pytest.mark.slow
def test_report_experiments_runs_them_and_fills_every_cell(tmp_path, monkeypatch):
    """`report --experiments` end to end (ten runs of gaydon, a few minutes): every claim
    gets its cell, the figures in them are the saved traces' own, and the rear-axle
    look-ahead removes the wide running the body axis shows."""
    import pyarrow.parquet as pq

    from sim.frontends.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["run", "--quiet", "--no-record"]) == 0
    assert main(["report", "--scenario", "gaydon", "--out", "rep", "--experiments"]) == 0
    index = (tmp_path / "rep" / "index.md").read_text()
    table = index[index.index("## The thesis's claims"):index.index("## The claims' exp")]
    rows = [line for line in table.splitlines() if line.startswith("| ") and
            not line.startswith(("| claim", "| ---"))]
    assert len(rows) == 7
    decides = [row.rstrip().removesuffix("|").rsplit(" | ", 1)[1].strip() for row in rows]
    assert all(cell and "needs the claims'" not in cell for cell in decides)
    assert (tmp_path / "rep" / "claims_experiments.png").stat().st_size > 30_000

    def columns(name):
        t = pq.read_table(tmp_path / "runs" / "claims" / name / "trace.parquet")
        return {k: t.column(k).to_numpy() for k in t.column_names}

    ratios = [a / b for a, b in zip(
        [np.abs(columns("heavy-model")["ctrl_x_2"][c.ticks]).max()
         for c in corners(columns("heavy-model"), 0.01)],
        [np.abs(columns("heavy-model-lqr")["ctrl_x_2"][c.ticks]).max()
         for c in corners(columns("heavy-model-lqr"), 0.01)], strict=True)]
    assert ", ".join(f"{r:.3f}" for r in ratios) + " with the mass ×1.5" in index
    body = right_corner_sides(columns("gaydon"), 0.01)
    along = right_corner_sides(columns("rear-axle"), 0.01)
    assert all(a < -0.02 and b < -0.02 for a, b in body)  # wide, entry and exit
    assert all(a > 0 for a, _ in along)  # in at every right-hand corner's entry
