"""The torque-speed limit of a DC motor at its supply voltage (an actuator of the firmware run).

A DC motor with torque constant ``kt`` (N m/A, at the wheel, gear included), winding
resistance ``R`` (ohm) and supply ``V`` (V) turning at ``omega`` (rad/s, the wheel
relative to the body, phi_i') can draw at most the current ``(+-V - kt omega) / R``, so
the torque it can apply lies between the two lines::

    tau_min(omega) = kt (-V - kt omega) / R,    tau_max(omega) = kt (V - kt omega) / R

(the stall torque ``kt V / R`` at rest, nothing beyond the no-load speed ``V / kt``).
The commanded torque is clipped to that band, continuously, as the wheel speed changes.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["MotorModel", "motor_torque"]


@dataclass(frozen=True, kw_only=True)
class MotorModel:
    """A DC motor at a fixed supply voltage.

    Attributes
    ----------
    kt : float
        Torque constant at the wheel (gear included), N m/A (= V s/rad).
    resistance : float
        Winding resistance, ohm.
    supply_voltage : float
        Supply voltage, V.
    """

    kt: float
    resistance: float
    supply_voltage: float

    @property
    def stall_torque(self) -> float:
        """``kt V / R``, N m."""
        return self.kt * self.supply_voltage / self.resistance

    @property
    def no_load_speed(self) -> float:
        """``V / kt``, rad/s."""
        return self.supply_voltage / self.kt

    def limits(self, omega: float) -> tuple[float, float]:
        """``(tau_min, tau_max)`` at wheel speed ``omega`` (rad/s relative to the body), N m."""
        k = self.kt / self.resistance
        back = self.kt * omega
        return k * (-self.supply_voltage - back), k * (self.supply_voltage - back)

    def apply(self, tau: float, omega: float) -> float:
        """The torque the motor delivers for the command ``tau`` (N m) at ``omega`` (rad/s)."""
        return motor_torque(tau, omega, self.kt, self.resistance, self.supply_voltage)


def motor_torque(tau: float, omega: float, kt: float, resistance: float, supply_voltage: float) -> float:
    """:meth:`MotorModel.apply` on plain floats: ``tau`` clipped to the band of :meth:`MotorModel.limits`
    (the firmware batch kernel compiles this function)."""
    k = kt / resistance
    back = kt * omega
    return min(max(tau, k * (-supply_voltage - back)), k * (supply_voltage - back))
