"""Per-wheel PI velocity loop with the motor's torque limit and the paper's output scaling (eq. 5).

Pure and transport-free so the drive agent, the in-process composition and the tests
share one implementation. Speeds are rim speeds (m/s), torques N m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field


class ControllerSettings(BaseModel):
    """Gains and limit of one wheel's loop.

    The defaults are sized for a 66 mm rim radius carrying about a seventh of a ~30 kg
    body; the vehicle file should set `torque_limit` from its motors.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    kp: float = Field(default=10.0, ge=0.0, description="N m per m/s of rim speed error")
    ki: float = Field(default=100.0, ge=0.0, description="N m per m of integrated rim speed error")
    torque_limit: float = Field(default=4.0, gt=0.0, description="N m, symmetric motor torque limit")


@dataclass(frozen=True)
class ControlOutput:
    tau: float  # N m, PI output after the torque limit: the wheel's load demand, the paper's tau_i
    tau_out: float  # N m, c * tau, what the motor is told to apply (eq. 5)


class WheelController:
    """PI with conditional integration as anti-windup.

    Conditional integration (freeze the integrator while the output is saturated and the
    error would drive it deeper) was chosen over back-calculation because it needs no
    extra tracking gain and keeps the integrator within the torque limit, which matters
    here: a wheel pressed against a step face saturates for seconds, and an unbounded
    integrator would fire a torque burst (and a slip) the moment the wheel frees itself.
    The slip factor c acts after the loop on purpose: the paper scales the loop's output,
    and feeding c back into the integrator would compound the reduction every tick.
    """

    def __init__(self, settings: ControllerSettings, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        self.settings = settings
        self.dt = dt
        self._integral = 0.0  # N m, the integral term ki * sum(e * dt)

    def reset(self) -> None:
        self._integral = 0.0

    def step(self, v_ref: float, v: float, c: float = 1.0) -> ControlOutput:
        """One tick. Any non-finite input (or an overflow) gives zero torque and leaves the state as it was.

        c is clipped to [0, 1]: eq. (5) only ever reduces, and a factor above 1 would
        push the motor past its torque limit.
        """
        s = self.settings
        err = v_ref - v
        p = s.kp * err
        integral = self._integral + s.ki * err * self.dt
        u = p + integral
        if not all(math.isfinite(x) for x in (u, c)):
            return ControlOutput(tau=0.0, tau_out=0.0)
        if abs(u) > s.torque_limit and u * err > 0.0:
            integral = self._integral
            u = p + integral
        self._integral = integral
        tau = min(s.torque_limit, max(-s.torque_limit, u))
        return ControlOutput(tau=tau, tau_out=min(1.0, max(0.0, c)) * tau)
