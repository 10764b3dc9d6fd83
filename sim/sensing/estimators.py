"""State estimators: between the sensors and the controller.

An estimator is any object with

- ``reset(readings)``: called once before the run with the first readings;
- ``step(readings) -> (vx, vy, yaw_rate, x, y, yaw)``: called once a control tick with
  the sensors' ``Readings``; the planner and the controller then read the estimate;

and, optionally, ``covariance`` (the estimate's n × n covariance, in the order of
``STATE``) and ``state`` (its n-vector), from which the run computes the normalised
estimation error squared (NEES) against the truth.

``[estimator]``'s ``mode`` picks ``truth`` (no estimator: the controller reads the true
state), ``ekf`` (``SingleTrackEkf``) or a user's ``package.module:Class`` /
``path/to/file.py:Class``, built like a controller (``period``, ``nominal_model`` and
``settings`` filled in where its constructor takes them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from emrac import VehicleParams

from ._ekf import Filter as _Filter
from .sensors import Readings

# The EKF's state, in order: body velocities, yaw rate, pose, the gyro's bias.
STATE = ("vx", "vy", "yaw_rate", "x", "y", "yaw", "gyro_bias")
# m/√s: the pose's own process noise (Euler over a tick, the body's roll and pitch, the
# localisation delay's approximate compensation)
POSITION_WALK = 0.012
MIN_SPEED = 1.0  # m/s: below it the tyre slip angles of the process model are held there


@dataclass(frozen=True)
class EstimatorSettings:
    """``[estimator]``: which estimator turns the sensors' readings into the state the
    planner and the controller read, and the EKF's process noise."""

    mode: str = field(default="truth", metadata={
        "doc": "truth (the controller reads the true state), ekf (an extended Kalman filter "
               "on the single-track model), package.module:Class or path/to/file.py:Class"})
    longitudinal_noise: float = field(default=0.2, metadata={
        "doc": "EKF process noise: σ of the unmodelled longitudinal acceleration",
        "unit": "m/s²", "range": "(0, 1e3]"})
    lateral_noise: float = field(default=0.05, metadata={
        "doc": "EKF process noise: σ of the unmodelled lateral acceleration (the tyres' "
               "difference from the linear model)", "unit": "m/s²", "range": "(0, 1e3]"})
    yaw_noise: float = field(default=0.5, metadata={
        "doc": "EKF process noise: σ of the unmodelled yaw acceleration", "unit": "rad/s²",
        "range": "(0, 1e3]"})
    bias_walk: float = field(default=math.radians(0.01), metadata={
        "doc": "EKF process noise: the gyro bias's random walk", "unit": "rad/s/√s",
        "range": "(0, 1e3]"})
    rolling_radius_scale: float = field(default=0.98, metadata={
        "doc": "EKF: the tyres' effective rolling radius over their unloaded radius (a "
               "production car calibrates it; 0.98 fits this car's tyres)",
        "range": "(0.5, 1.5]"})
    wheel_speed_error: float = field(default=0.03, metadata={
        "doc": "EKF: σ of the wheel speeds' mean as a measure of vx (slip, yaw)",
        "unit": "m/s", "range": "(0, 1e3]"})

    @property
    def is_truth(self) -> bool:
        return self.mode == "truth"


class SingleTrackEkf:
    """An extended Kalman filter on the nominal single-track model.

    State z = (vx, vy, r, X, Y, ψ, b): body velocities, yaw rate, pose and the gyro's
    bias. Inputs: the measured steering angle δ and longitudinal acceleration ax.
    Process (linear tyres Fyf = Cf·αf, Fyr = Cr·αr, αf = δ − (vy + lf·r)/vx,
    αr = −(vy − lr·r)/vx):

        v̇x = ax + r·vy,  v̇y = (Fyf + Fyr)/m − r·vx,  ṙ = (lf·Fyf − lr·Fyr)/Iz,
        Ẋ = vx·cos ψ − vy·sin ψ,  Ẏ = vx·sin ψ + vy·cos ψ,  ψ̇ = r,  ḃ = 0

    discretised by Euler over the control period. Updates, each a scalar one as its
    sample arrives: the gyro (r + b), the wheel speeds' mean (vx) and the localisation
    (X, Y, ψ). A localisation sample is ``position_age`` old: its innovation is taken
    against the estimate of that time (kept in a ring) and applied to today's state with
    today's covariance, the usual cheap compensation of a measurement delay.
    """

    name = "ekf"

    def __init__(self, nominal_model: VehicleParams, period: float,
                 settings: EstimatorSettings, sensor_figures: dict[str, float],
                 wheel_radius: float):
        v = nominal_model
        self.period = period
        self.m, self.Iz, self.lf, self.lr = v.mass, v.yaw_inertia, v.lf, v.lr
        scale = v.cornering_stiffness_scale
        self.Cf = v.cornering_stiffness_front * scale
        self.Cr = v.cornering_stiffness_rear * scale
        self.wheel_radius = wheel_radius * settings.rolling_radius_scale
        wheel_radius = self.wheel_radius
        f = sensor_figures
        dt_imu = max(f["imu_period"], period)
        floor = 1e-6  # ideal sensors: a small variance keeps the updates well posed
        self.r_gyro = max(f["gyro_noise"] ** 2 / dt_imu, floor ** 2)
        self.r_position = max(f["position_noise"], floor) ** 2
        self.r_heading = max(f["heading_noise"], floor) ** 2
        self.r_wheels = (f["wheel_noise"] * wheel_radius) ** 2 / 4.0 + \
            settings.wheel_speed_error ** 2
        self.accel_var = f["accel_noise"] ** 2 / dt_imu + f["accel_bias"] ** 2
        T = period
        self.Q = np.diag([
            (settings.longitudinal_noise ** 2 + self.accel_var) * T,
            settings.lateral_noise ** 2 * T, settings.yaw_noise ** 2 * T,
            POSITION_WALK ** 2 * T, POSITION_WALK ** 2 * T, 1e-10 * T,
            settings.bias_walk ** 2 * T])
        self.P0 = np.diag([0.5 ** 2, 0.2 ** 2, 0.05 ** 2,
                           max(f["position_noise"], 0.01) ** 2,
                           max(f["position_noise"], 0.01) ** 2,
                           max(f["heading_noise"], 0.001) ** 2,
                           max(f["gyro_bias"], math.radians(0.01)) ** 2])
        self.state = np.zeros(7)
        self.covariance = self.P0.copy()
        self._F = np.eye(7)  # the Jacobian, its entries rewritten each prediction
        # the model's constants as _ekf.single_track reads them (the last: vy_dynamics)
        self._params = np.array([period, self.m, self.Iz, self.lf, self.lr, self.Cf,
                                 self.Cr, MIN_SPEED, 1.0])
        self._bind()

    @property
    def vy_dynamics(self) -> bool:
        """False: vy a random walk (an ablation: what the single-track model's vy buys)."""
        return self._params[-1] != 0.0

    @vy_dynamics.setter
    def vy_dynamics(self, on: bool) -> None:
        self._params[-1] = 1.0 if on else 0.0

    def reset(self, r: Readings) -> None:
        vx = sum(r.wheel_speeds) * 0.25 * self.wheel_radius
        self.state = np.array([vx, 0.0, r.yaw_rate, r.x, r.y, r.yaw, 0.0])
        self.covariance = self.P0.copy()
        self._bind()

    def _bind(self) -> None:
        """The compiled filter (``_ekf.Filter``) on today's arrays (reset makes new ones),
        with an empty ring of past poses."""
        self._filter = _Filter(self.state, self.covariance, self._F, self.Q, self._params,
                               (self.wheel_radius, self.r_gyro, self.r_wheels,
                                self.r_position, self.r_heading))
        self._step = self._filter.step

    def __getstate__(self) -> dict:  # the compiled filter is rebound, its ring carried
        state = self.__dict__.copy()
        state.pop("_step", None)
        state["_filter"] = state["_filter"].ring()
        return state

    def __setstate__(self, state: dict) -> None:
        ring = state.pop("_filter")
        self.__dict__.update(state)
        self._bind()
        self._filter.load_ring(*ring)

    def step(self, r: Readings) -> tuple[float, float, float, float, float, float]:
        """One control tick, in C (``_ekf.Filter.step``), in this order:

        - the prediction: z ← f(z, δ, ax) by Euler (the model of the class docstring
          written out), F its Jacobian, P ← F·P·Fᵀ + Q; the predicted pose joins a ring;
        - where a gyro sample arrived, its update (r + b); where wheel speeds did, the
          update by their mean (vx, with the rolling radius);
        - where a localisation sample arrived, the updates of X, Y and ψ, each innovation
          against the ring's pose ``position_age`` ago; then ψ is wrapped to [−π, π) and
          the ring cut to the 2·lag + 2 poses the next sample can reach back to;
        - every 64 ticks P ← (P + Pᵀ)/2 (rounding makes it drift from symmetric, slowly).

        Each scalar update by a measurement of z[i] (+ z[j]), with Ph = P·hᵀ and s = h·Ph
        + R: the gain Ph/s; z += gain·ν, P −= gain·Phᵀ. Returns the estimate as plain
        floats (numpy scalars would make every later sum numpy's, at several times the
        cost)."""
        return self._step(r)


def nees_of(trace, covariances: bytes | bytearray) -> np.ndarray:
    """εₖ = x̃ₖᵀPₖ⁻¹x̃ₖ of every tick: the true state (the trace's ``vx`` … ``yaw`` and
    ``true_gyro_bias``) against the estimate (``est_…``), with each tick's covariance
    (``STATE`` order, float64, one tick's after another's); NaN where one is singular."""
    n = len(STATE)
    P = np.frombuffer(covariances, dtype=np.float64).reshape(-1, n, n)
    true = np.column_stack([trace[c] for c in ("vx", "vy", "yaw_rate", "x", "y", "yaw",
                                                "true_gyro_bias")])
    est = np.column_stack([trace[f"est_{c}"] for c in ("vx", "vy", "yaw_rate", "x", "y",
                                                        "yaw", "gyro_bias")])
    err = true - est
    err[:, 5] = (err[:, 5] + math.pi) % (2.0 * math.pi) - math.pi
    P = 0.5 * (P + np.transpose(P, (0, 2, 1)))
    try:
        solved = np.linalg.solve(P, err[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return np.array([_one_nees(Pk, ek) for Pk, ek in zip(P, err, strict=True)])
    return np.einsum("ij,ij->i", err, solved)


def _one_nees(P: np.ndarray, err: np.ndarray) -> float:
    try:
        return float(err @ np.linalg.solve(P, err))
    except np.linalg.LinAlgError:
        return math.nan
