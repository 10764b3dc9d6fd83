"""A linear single-track plant for testing controllers without a physics engine.

The plant is the same linear model family as the controller's (its own parameters), taken
relative to the desired path of curvature κdes(s), discretised exactly (scipy's expm) at
the control period, with an optional pure transport delay of whole ticks on the command.
The look-ahead offset is the small-angle geometry ηla ≈ ½κdes ξ² − e − ξ eψ.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from emrac import LookAheadPlanner, Measurement, VehicleParams, lateral_model


@dataclass
class LinearRun:
    t: np.ndarray
    s: np.ndarray
    path_offset: np.ndarray  # plant's lateral offset from the desired path (m)
    kappa_des: np.ndarray
    records: dict


def corner_profile(straight=200.0, corner=150.0, kappa=0.01, ramp=40.0, repeats=4):
    """κdes(s) for repeated corners of alternating sign separated by straights."""
    knots, values = [0.0], [0.0]
    s = 0.0
    for i in range(repeats):
        sign = 1 if i % 2 == 0 else -1
        for ds, k in ((straight, 0.0), (ramp, sign * kappa), (corner, sign * kappa),
                      (ramp, 0.0)):
            s += ds
            knots.append(s)
            values.append(k)
    s += straight
    knots.append(s)
    values.append(0.0)
    knots, values = np.array(knots), np.array(values)
    return (lambda q: float(np.interp(q % s, knots, values))), s


def simulate(controller, plant: VehicleParams, planner: LookAheadPlanner, kappa_of_s,
             duration: float, vx: float = 15.0, transport_delay_ticks: int = 0,
             record_every: int = 1, side_acceleration: float = 0.0) -> LinearRun:
    """``side_acceleration`` (m/s²) is a persistent disturbance on the lateral velocity
    (a crosswind or a road's camber), the same every tick."""
    T = controller.period
    A, B, E = lateral_model(plant, vx)
    n = len(B)
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n], aug[:n, n], aug[:n, n + 1] = A, B, E
    zoh = expm(aug * T)
    Ad, Bd, Ed = zoh[:n, :n], zoh[:n, n], zoh[:n, n + 1]
    x = np.zeros(n)
    queue = deque([0.0] * transport_delay_ticks)
    xi = planner.distance_ahead_of_cg(vx)
    steps = int(round(duration / T))
    shapes = controller.record_shapes()
    keep = steps // record_every
    recs = {k: np.zeros((keep, *shp)) for k, shp in shapes.items()}
    t_out, s_out, e_out, k_out = (np.zeros(keep) for _ in range(4))
    m = Measurement(vx=vx, lookahead_distance=planner.lookahead_distance(vx))
    s = 0.0
    j = 0
    for k in range(steps):
        kappa_here = kappa_of_s(s)
        kappa_ahead = kappa_of_s(s + xi)
        e, epsi = x[2], x[3]
        offset_la = 0.5 * kappa_ahead * xi * xi - e - xi * epsi
        m.vy, m.yaw_rate = x[0], x[1]
        m.steering = x[4] if n == 5 else 0.0
        m.lookahead_offset = offset_la
        m.reference_curvature = planner.curvature(offset_la, vx)
        m.path_curvature = kappa_here
        m.heading_error = epsi
        m.front_axle_offset = -(e + plant.lf * epsi) + 0.5 * kappa_here * plant.lf ** 2
        u = controller.step(m)
        queue.append(u)
        applied = queue.popleft()
        x = Ad @ x + Bd * applied + Ed * kappa_here
        x[0] += side_acceleration * T
        s += vx * T
        if k % record_every == 0 and j < keep:
            t_out[j], s_out[j], e_out[j], k_out[j] = k * T, s, x[2], kappa_here
            for name, value in controller.record().items():
                recs[name][j] = value
            j += 1
    return LinearRun(t_out, s_out, e_out, k_out, recs)
