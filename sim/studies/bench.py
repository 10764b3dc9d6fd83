"""``emrac-sim bench``: the closed loop's speed against raw MuJoCo stepping of the same
compiled scene, measured interleaved in one process (shared machines are noisy: compare
ratios, not absolutes)."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import mujoco

from sim.experiment.closed_loop import Experiment, run
from sim.experiment.scenario import load_scenario
from tracks import InputError


def _raw(exp: Experiment, ticks: int, nstep: int) -> float:
    """Wall time of ``ticks`` × mj_step(nstep) with constant controls: the car rolling at
    its start speed on the road's friction, nothing else in Python."""
    plant = exp.plant
    exp.place_at_start()
    plant.tyres.update((exp.friction.mu,) * 4)
    plant.car.set_steering(0.0)
    plant.car.set_torque(plant.rolling_torque)
    m, d = plant.model, plant.data
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(ticks):
        step(m, d, nstep=nstep)
    return time.perf_counter() - t0


def benchmark(scenario: str = "gaydon", ticks: int = 5000, repeats: int = 3,
              tyre: str | None = None, against: str | None = None,
              against_scenario: str | None = None) -> dict:
    """Raw stepping, the closed loop, and the closed loop with recording, interleaved
    ``repeats`` times after an untimed warm-up. Rates are medians over the repeats; the
    ratios are medians of the same quotients taken within each repeat (measurements
    seconds apart share the machine's state, so these are steadier than quotients of
    medians). Each repeat times the raw stepping just before and just after its closed
    loop and takes their mean: on a shared machine whose speed drifts over seconds, a raw
    timing on one side only made the ratio swing by ±0.1 from one repeat to the next.

    The recording overhead is the time spent writing the recording over the loop time of
    the same run: the loop itself does not know whether it is recorded (every run keeps
    its trace), so that write is all that recording adds. Comparing two separate runs
    instead measured mostly the machine's noise (−18 % to +39 % on one busy afternoon, for
    a write that costs 4–5 %).

    ``tyre`` sets the plant's tyre model; ``against`` times the closed loop of the same
    scenario with another tyre model in the same repeats (``against_*`` keys);
    ``against_scenario`` times another scenario's closed loop instead (with ``against``'s
    tyres if given), e.g. a disturbance's cost against the undisturbed run."""
    if ticks < 1 or repeats < 1:
        raise InputError("bench", f"--ticks and --repeats must be ≥ 1, found {ticks}, "
                         f"{repeats}")
    from sim.experiment.saving import write_recording

    sc = load_scenario(scenario, [f'tyres.mode="{tyre}"'] if tyre else None)
    exp = Experiment.build(sc)
    rival = None  # the same (or the other) scenario on the `against` tyres
    if against is not None or against_scenario is not None:
        rival_tyre = against or tyre
        rival = Experiment.build(load_scenario(
            against_scenario or scenario,
            [f'tyres.mode="{rival_tyre}"'] if rival_tyre else None))
        run(rival, max_ticks=10)
    against_closed: list[float] = []
    dt = sc.settings.simulation.timestep
    nstep = sc.settings.simulation.steps_per_tick
    raw, closed, recorded = [], [], []
    writes = []  # the recording's write time over the same repeat's loop time
    parts: dict[str, list[float]] = {k: [] for k in ("projection", "planner", "controller",
                                                      "sensing", "other")}
    with tempfile.TemporaryDirectory() as tmp:
        # Warm-up: the design schedule's cache and the recorder's first-use set-up.
        write_recording(Path(tmp) / "warm-up.rrd", [(sc.name, run(exp, max_ticks=10))])
        ran_ticks = run(exp, max_ticks=ticks).trace.ticks  # how far a run gets
        for _ in range(repeats):
            before = _raw(exp, ran_ticks, nstep)
            t0 = time.perf_counter()
            result = run(exp, max_ticks=ticks)
            closed.append(time.perf_counter() - t0)
            raw.append(0.5 * (before + _raw(exp, ran_ticks, nstep)))
            t0 = time.perf_counter()
            result = run(exp, max_ticks=ticks)
            t1 = time.perf_counter()
            write_recording(Path(tmp) / "bench.rrd", [(sc.name, result)])
            recorded.append(time.perf_counter() - t0)
            writes.append((time.perf_counter() - t1) / (t1 - t0))
            if rival is not None:
                t0 = time.perf_counter()
                rival_ticks = run(rival, max_ticks=ticks).trace.ticks
                against_closed.append((time.perf_counter() - t0) / rival_ticks)
            timers: dict = {}  # a separate, instrumented run for the per-tick parts
            run(exp, max_ticks=ticks, timers=timers)
            # Per tick, in the instrumented run: the project's parts and the rest of its
            # Python work (everything but the physics).
            n = timers["ticks"]
            other = timers["wall"] - timers["physics"] - timers["projection"] - \
                timers["planner"] - timers["controller"] - timers["sensing"]
            for key, value in (("projection", timers["projection"]),
                               ("planner", timers["planner"]),
                               ("controller", timers["controller"]),
                               ("sensing", timers["sensing"]), ("other", other)):
                parts[key].append(1e6 * value / n)
    steps = ran_ticks * nstep
    med = statistics.median
    extra = {}
    if rival is not None:
        per_tick = [c / ran_ticks for c in closed]
        extra = {"against_tyre": rival.settings.scene.tyres.mode,
                 "against_scenario": rival.scenario.name,
                 "against_closed_loop_steps_per_s": nstep / med(against_closed),
                 "closed_loop_speed_ratio_to_against":
                     med(a / c for a, c in zip(against_closed, per_tick, strict=True))}
    return {
        "scenario": sc.name,
        "tyre": sc.settings.scene.tyres.mode,
        "timestep_s": dt,
        "physics_steps": steps,
        "raw_steps_per_s": steps / med(raw),
        "closed_loop_steps_per_s": steps / med(closed),
        "closed_loop_recording_steps_per_s": steps / med(recorded),
        "ratio": med(r / c for r, c in zip(raw, closed, strict=True)),
        "ratio_recording": med(r / c for r, c in zip(raw, recorded, strict=True)),
        "real_time_factor": ran_ticks * sc.settings.simulation.control_period / med(closed),
        "recording_overhead": med(writes),
        "per_tick_us": {k: med(v) for k, v in parts.items()},
        **extra,
    }


class HeadingLaw:
    """δf = L·κdes − kψ·Δψ + kη·ηe,la/dla: the policy the environment benchmark steers
    with, here as a controller for the closed loop to run the same law."""

    name = "heading-law"
    needs_front_axle = False
    wheelbase, heading_gain, offset_gain = 2.8, 0.5, 0.5

    def reset(self) -> None:
        pass

    def step(self, m) -> float:
        return self.wheelbase * m.path_curvature - self.heading_gain * m.heading_error + \
            self.offset_gain * m.lookahead_offset / m.lookahead_distance
