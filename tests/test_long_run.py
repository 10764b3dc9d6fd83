"""A long unattended run: 30+ simulated minutes on a real circuit at its own speed profile."""

from __future__ import annotations

import numpy as np
import pytest

from sim.experiment.closed_loop import Experiment, run
from sim.experiment.metrics import compute_metrics
from sim.experiment.scenario import load_scenario


@pytest.mark.slow
def test_thirty_minutes_on_brands_hatch_keep_gains_bounded_and_errors_flat():
    exp = Experiment.build(load_scenario("brands-hatch", ["laps=9"]))
    result = run(exp)
    m = compute_metrics(result)
    assert m["status"] == "finished"
    assert m["sim_time_s"] >= 30 * 60
    assert m["gains_within_bounds"] is True
    assert m["switching_norm_max"] <= 0.02
    tr = result.trace
    lap = (tr["s"] // exp.track.length).astype(int)
    rms = [float(np.sqrt(np.mean(tr["cross_track_error"][lap == k] ** 2))) for k in range(9)]
    print("cross-track RMS per lap (m):", [round(r, 4) for r in rms])
    assert max(rms[1:]) <= 1.05 * rms[0]  # no lap is worse than the first
    assert rms[-1] <= rms[0] + 1e-3
