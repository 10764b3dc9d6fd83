"""Reference-model design and its schedule over speed.

At each speed: LQR state feedback K0 (u = K0 x), Am = A + B K0; feedforward
KR0 = −(Cη Am⁻¹ E)/(Cη Am⁻¹ B) so that ηe settles to zero on constant curvature;
Bm = B KR0 + E; the Lyapunov matrix P of Amᵀ P + P Am = −QL and Ce = Bᵀ P; the exact
zero-order-hold discretisation (Φ, Γ) of ẋm = Am xm + Bm κref at the controller period.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_continuous_lyapunov

from .model import VehicleParams, lateral_model


@dataclass(frozen=True)
class DesignWeights:
    """LQR weights Qc (diagonal, per state; the 5th only with an actuator state) and Rc,
    and the Lyapunov weight QL = ``lyapunov_weight`` · I."""

    state_weights: tuple[float, ...] = field(default=(0.0, 1.0, 2.0, 20.0, 0.0), metadata={
        "doc": "Qc: LQR state weights (vy, rz, ηe, Δψ, δa)", "range": "[0, )"})
    input_weight: float = field(default=50.0, metadata={
        "doc": "Rc: LQR input weight", "range": "(0, 1e9]"})
    lyapunov_weight: float = field(default=1.0, metadata={
        "doc": "w in the Lyapunov weight QL = w·I", "range": "(0, 1e9]"})

    def __post_init__(self) -> None:
        if len(self.state_weights) != 5:
            raise ValueError(f"state_weights: expected 5 weights (vy, rz, ηe, Δψ, δa), found "
                             f"{len(self.state_weights)}")


@dataclass(frozen=True, eq=False)
class ReferenceDesign:
    speed: float
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    K0: np.ndarray
    KR0: float
    Am: np.ndarray
    Bm: np.ndarray
    P: np.ndarray
    Ce: np.ndarray


def design(p: VehicleParams, vx: float, w: DesignWeights | None = None) -> ReferenceDesign:
    w = w or DesignWeights()
    A, B, E = lateral_model(p, vx)
    n = p.state_size
    Q = np.diag(np.asarray(w.state_weights[:n], dtype=float))
    Bc = B.reshape(n, 1)
    S = solve_continuous_are(A, Bc, Q, np.array([[w.input_weight]]))
    K0 = -(Bc.T @ S).ravel() / w.input_weight
    Am = A + np.outer(B, K0)
    c_eta = np.zeros(n)
    c_eta[2] = 1.0
    KR0 = float(-(c_eta @ np.linalg.solve(Am, E)) / (c_eta @ np.linalg.solve(Am, B)))
    Bm = B * KR0 + E
    P = solve_continuous_lyapunov(Am.T, -w.lyapunov_weight * np.eye(n))
    Ce = B @ P
    return ReferenceDesign(vx, A, B, E, K0, KR0, Am, Bm, P, Ce)


class DesignSchedule:
    """Designs tabulated on a speed grid, linearly interpolated in between (and held at
    the ends). Everything a controller tick needs is packed in one row per speed
    (K0 | KR0 | Ce | Φ row-major | Γ, sliced by the ``sl_*`` attributes), so a controller
    handles one row per tick."""

    def __init__(self, p: VehicleParams, period: float, weights: DesignWeights | None = None,
                 speeds: np.ndarray | None = None):
        self.params, self.period = p, period
        self.weights = weights or DesignWeights()
        self.speeds = np.arange(2.0, 40.01, 0.5) if speeds is None else np.asarray(speeds)
        n = p.state_size
        self.n = n
        rows = [self._row(design(p, float(v), self.weights), period) for v in self.speeds]
        self.table = np.array(rows)
        # Slices into a packed row.
        self.sl_K0 = slice(0, n)
        self.sl_KR0 = n
        self.sl_Ce = slice(n + 1, 2 * n + 1)
        self.sl_Phi = slice(2 * n + 1, 2 * n + 1 + n * n)
        self.sl_Gamma = slice(2 * n + 1 + n * n, 3 * n + 1 + n * n)

    @staticmethod
    def _row(d: ReferenceDesign, period: float) -> np.ndarray:
        n = len(d.B)
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n], aug[:n, n] = d.Am, d.Bm
        zoh = expm(aug * period)
        return np.concatenate([d.K0, [d.KR0], d.Ce, zoh[:n, :n].ravel(), zoh[:n, n]])

    def at(self, vx: float) -> dict[str, np.ndarray | float]:
        """The interpolated design at ``vx``, unpacked (for inspection and tests)."""
        row = np.array([np.interp(vx, self.speeds, col) for col in self.table.T])
        n = self.n
        return {"K0": row[self.sl_K0], "KR0": float(row[self.sl_KR0]), "Ce": row[self.sl_Ce],
                "Phi": row[self.sl_Phi].reshape(n, n), "Gamma": row[self.sl_Gamma]}


@lru_cache(maxsize=32)
def cached_schedule(p: VehicleParams, period: float, weights: DesignWeights) -> DesignSchedule:
    return DesignSchedule(p, period, weights)
