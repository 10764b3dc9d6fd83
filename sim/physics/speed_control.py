"""The speed controller (the thesis's "ACC"): PI on the speed error with feedforward of the
previewed desired acceleration and the driving resistances, as a total wheel torque."""

from __future__ import annotations

from dataclasses import dataclass

AIR_DENSITY = 1.2


@dataclass(frozen=True)
class SpeedControlGains:
    """``kp`` (1/s) and ``ki`` (1/s²) act on the speed error as an acceleration demand;
    ``preview`` (s) looks ahead on vdes(s) for the feedforward acceleration."""

    kp: float = 1.0
    ki: float = 0.1
    preview: float = 1.0
    torque_limit: float = 4000.0


class SpeedController:
    def __init__(self, mass: float, wheel_radius: float, rolling_torque: float,
                 drag_area: float, gains: SpeedControlGains | None = None):
        self.mass, self.radius = mass, wheel_radius
        self.rolling_torque, self.drag_area = rolling_torque, drag_area
        self.gains = gains or SpeedControlGains()
        self.integral = 0.0
        # Products of constants, grouped as the formulas below evaluate them (same bits).
        self._drag_factor = 0.5 * AIR_DENSITY * drag_area
        self._mass_radius = mass * wheel_radius

    def reset(self) -> None:
        self.integral = 0.0

    def step(self, speed: float, desired: float, desired_ahead: float, dt: float) -> float:
        """Total wheel torque (N·m, > 0 drive, < 0 brake) for the next period."""
        g = self.gains
        error = desired - speed
        accel_ff = (desired_ahead - desired) / g.preview
        demand = accel_ff + g.kp * error + g.ki * self.integral
        # rolling + ½ρ·CdA·v²·r, and m·r·a + resistance
        resist = self.rolling_torque + self._drag_factor * speed * speed * self.radius
        torque = self._mass_radius * demand + resist
        limit = g.torque_limit
        limited = -limit if torque < -limit else (limit if torque > limit else torque)
        if limited == torque:  # anti-windup: integrate only while unsaturated
            self.integral += error * dt
        return limited
