"""The Python API: one call runs a scenario and gives back its status, metrics and trace.

>>> import sim
>>> "gaydon" in sim.scenarios()
True
>>> result = sim.run("gaydon", overrides={"simulation.time_limit": 5.0})
>>> result.status  # the time limit came before the end of the track
'time_limit'
>>> result.trace.num_rows  # one row per 10 ms control tick
501
>>> result.trace.schema.field("cross_track_error").metadata[b"unit"]
b'm'
>>> round(result.metrics["distance_m"])  # the same dict as metrics.json
53
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from emrac.interface import Controller
from sim.experiment.closed_loop import Experiment, RunResult
from sim.experiment.closed_loop import run as run_experiment
from sim.experiment.metrics import compute_metrics
from sim.experiment.output import write_json, write_table
from sim.experiment.saving import controller_units, run_label, write_recording
from sim.experiment.scenario import Scenario, known_scenarios, load_scenario

Overrides = Mapping[str, Any] | Iterable[str] | None


def scenarios() -> list[str]:
    """The shipped scenarios' names."""
    return known_scenarios()


def run(scenario: str | Scenario = "gaydon", overrides: Overrides = None,
        controller: str | Controller | None = None, track: str | None = None,
        progress: bool = False) -> Result:
    """Drive one scenario and return its ``Result``.

    ``scenario`` is a shipped name, a ``.toml`` path or a loaded ``Scenario``;
    ``overrides`` a dict of dotted scenario keys to values (``{"speed.v_max": 18.0}``) or
    ``key=value`` strings as ``--set`` takes them; ``controller`` a registered name
    (``"lqr"``), a ``"package.module:Class"`` or ``"path/file.py:Class"`` spec, or an
    object with ``reset()`` and ``step(measurement)``; ``track`` replaces the scenario's
    track (a shipped name or a centreline CSV). Bad input raises ``tracks.InputError``,
    naming the key; a controller that fails mid-run gives ``status == "controller_error"``
    and says why in ``error``.

    >>> import sim
    >>> class Straight:  # any object with reset() and step() is a controller
    ...     def reset(self): pass
    ...     def step(self, m): return 0.0
    >>> result = sim.run(controller=Straight(), overrides=["simulation.time_limit=60"])
    >>> result.status, result.metrics["controller"]  # Gaydon's first corner ends it
    ('left_road', 'Straight')
    """
    if isinstance(scenario, Scenario):
        if overrides:
            raise TypeError("overrides apply to a scenario's name or file; a loaded "
                            "Scenario already has its own")
        sc = scenario
    else:
        sc = load_scenario(scenario, overrides)
    exp = Experiment.build(sc, track_override=track, controller=controller)
    return Result(run_experiment(exp, progress=progress), track is not None,
                  controller is not None)


class Result:
    """A finished run: ``status`` (``"finished"``, ``"left_road"``, …), ``metrics`` (the
    dict ``emrac-sim run`` writes as metrics.json), ``trace`` (a ``pyarrow.Table``, one
    row per control tick, each field's unit in its metadata), ``error`` (why a
    ``controller_error`` run ended), ``label`` (the default output folder's name)."""

    def __init__(self, result: RunResult, track_chosen: bool = False,
                 controller_chosen: bool = False):
        self.run_result = result
        self.status: str = result.status
        self.error: str | None = result.error
        self.metrics: dict = compute_metrics(result)
        self.label = run_label(result.experiment, track_chosen, controller_chosen)
        self._table = None

    def __repr__(self) -> str:
        m = self.metrics
        return (f"<Result {self.label}: {self.status}, {m['ticks']} ticks, ηxt rms "
                f"{m['cross_track_rms_m']:.4f} m>")

    @property
    def trace(self):
        """The whole trace as a ``pyarrow.Table`` (built once, on first use)."""
        if self._table is None:
            self._table = self.run_result.trace.to_arrow(controller_units(self.run_result))
        return self._table

    def to_pandas(self):
        """The trace as a ``pandas.DataFrame`` (needs pandas)."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("Result.to_pandas needs pandas: pip install pandas") from None
        return self.trace.to_pandas()

    def save(self, folder: str | Path) -> Path:
        """Write ``metrics.json`` and ``trace.parquet`` into ``folder`` (made if needed);
        returns the folder."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        write_json(folder / "metrics.json", self.metrics)
        write_table(folder / "trace.parquet", self.trace)
        return folder

    def record(self, path: str | Path) -> Path:
        """Write the run's Rerun recording (``.rrd``); returns the path."""
        path = Path(path)
        write_recording(path, [(self.run_result.experiment.scenario.name, self.run_result)],
                        label=self.label)
        return path
