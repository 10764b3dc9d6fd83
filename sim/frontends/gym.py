"""A Gymnasium environment: the agent steers, the speed controller keeps the profile.

Needs the ``[gym]`` extra (``pip install -e '.[gym]'``, gymnasium ≥ 1.0). Importing this
module registers ``emrac/Track-v0``::

    import gymnasium as gym
    env = gym.make("sim.frontends.gym:emrac/Track-v0", scenario="gaydon")

**Action**: the front road-wheel angle command δf,des (rad), a Box of shape (1,) within
± the controller model's ``steer_limit``. The plant delays and lags it like any
controller's command; a command outside the box is clipped to it.

**Observation**: the ``Measurement`` a controller sees each 10 ms tick, in
``OBSERVATION`` order (units and bounds there), each value clipped into its bounds.

**Reward** per step: ``−(ηxt / 1 m)² − 0.01·(δ̇cmd / 1 rad/s)²``, with ηxt the cross-track
error after the step and δ̇cmd the change of the command over the period; a step that
ends the episode by leaving the road or spinning adds ``−100``.

**Episode end**: *terminated* when the car leaves the road, spins, stalls or the physics
fails (``info["status"]`` says which); *truncated* at the end of the track (the laps
done, ``status == "finished"``) or at the scenario's time limit. Everything is
deterministic: ``reset(seed=...)`` seeds only ``np_random`` (the simulation has no
randomness), so the same actions give the same observations.
``reset(options={"scenario": ..., "overrides": ...})`` switches scenario (the track and
plant are built once per scenario, not per episode).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - the extra is missing
    raise ImportError("sim.frontends.gym needs gymnasium: pip install -e '.[gym]'") from None

from emrac import Measurement
from sim.experiment.closed_loop import Experiment, TickLoop, tick_loop
from sim.experiment.scenario import load_scenario

ENV_ID = "emrac/Track-v0"
# (Measurement field, unit, low, high): the observation vector, in order.
OBSERVATION = (
    ("vx", "m/s", 0.0, 100.0),
    ("vy", "m/s", -50.0, 50.0),
    ("yaw_rate", "rad/s", -10.0, 10.0),
    ("steering", "rad", -1.5, 1.5),
    ("reference_curvature", "1/m", -1.0, 1.0),
    ("lookahead_offset", "m", -100.0, 100.0),
    ("lookahead_distance", "m", 0.0, 600.0),
    ("front_axle_offset", "m", -100.0, 100.0),
    ("heading_error", "rad", -math.pi, math.pi),
    ("path_curvature", "1/m", -1.0, 1.0),
    ("cross_track_error", "m", -100.0, 100.0),
)
STEER_RATE_WEIGHT = 0.01  # s²/rad²: the steering-rate term's weight against ηxt² (1/m²)
FAILURE_PENALTY = 100.0
FAILURES = ("left_road", "spun")
TRUNCATIONS = ("finished", "time_limit")


class TrackEnv(gymnasium.Env):
    """A scenario's car on its track, steered by the agent (see the module's notes)."""

    metadata = {"render_modes": []}

    def __init__(self, scenario: str = "gaydon", overrides: Mapping[str, Any] | None = None,
                 track: str | None = None):
        self._track = track
        self._key: tuple | None = None
        self._build(scenario, overrides)
        low = np.array([lo for _, _, lo, _ in OBSERVATION])
        high = np.array([hi for _, _, _, hi in OBSERVATION])
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self._low, self._high = low.tolist(), high.tolist()
        self._loop: TickLoop | None = None
        self._meas = Measurement()

    def _build(self, scenario: str, overrides: Mapping[str, Any] | None) -> None:
        key = (scenario, repr(sorted(dict(overrides or {}).items())))
        if key == self._key:
            return
        sc = load_scenario(scenario, overrides)
        self.experiment = Experiment.build(sc, track_override=self._track)
        self._key = key
        limit = sc.settings.nominal_model.steer_limit
        self.action_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float64)
        self._limit = limit
        self._period = sc.settings.simulation.control_period

    def _observe(self) -> np.ndarray:
        m, low, high = self._meas, self._low, self._high
        values = (m.vx, m.vy, m.yaw_rate, m.steering, m.reference_curvature,
                  m.lookahead_offset, m.lookahead_distance, m.front_axle_offset,
                  m.heading_error, m.path_curvature, m.cross_track_error)
        return np.array([lo if v < lo else hi if v > hi else v
                         for v, lo, hi in zip(values, low, high, strict=True)])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and ("scenario" in options or "overrides" in options):
            self._build(options.get("scenario", self._key[0]), options.get("overrides"))
        self.close()
        self._meas = Measurement()
        self._loop = tick_loop(self.experiment, self._meas, None)
        next(self._loop)  # the first tick's measurement
        self._command = 0.0
        self._steps = 0
        return self._observe(), {"status": None, "distance_m": 0.0}

    def step(self, action):
        if self._loop is None:
            raise RuntimeError("call reset() before step()")
        a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        a = -self._limit if a < -self._limit else self._limit if a > self._limit else a
        if not math.isfinite(a):
            raise ValueError(f"the action must be a finite steering angle, got {action!r}")
        rate = (a - self._command) / self._period
        self._command = a
        self._steps += 1
        try:
            status = self._loop.send(a)
        except StopIteration as stop:  # the physics failed during the step
            self._loop = None
            status = stop.value.status
        reward = -self._meas.cross_track_error ** 2 - STEER_RATE_WEIGHT * rate * rate
        terminated = status is not None and status not in TRUNCATIONS
        truncated = status in TRUNCATIONS
        if status in FAILURES:
            reward -= FAILURE_PENALTY
        if terminated or truncated:
            self.close()
        info = {"status": status, "time_s": self._steps * self._period}
        return self._observe(), reward, terminated, truncated, info

    def close(self) -> None:
        if self._loop is not None:
            self._loop.close()  # its finally: MuJoCo's warning hook is released
            self._loop = None


gymnasium.register(id=ENV_ID, entry_point="sim.frontends.gym:TrackEnv")
