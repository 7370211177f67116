"""Slip-dependent wheel-ground friction and the slip ratio it depends on.

Bullet's Coulomb contact has static = kinetic friction, so a spinning wheel would keep all its
traction and no traction controller could ever show a gain. The sim therefore sets each wheel's
friction coefficient every physics step from that wheel's current slip.

The curve is the friction *limit* at a given slip, not a force-slip curve: Bullet's contact sticks
below its limit, which plays the part of the tyre's elastic low-slip region. So the limit starts at
the sliding value (a locked or parked wheel still has sliding grip), rises smoothly to the peak at
`peak_slip` and falls smoothly back to the sliding value at full slip:

    mu(s) = sliding + (peak - sliding) * b(|s|)
    b(x) = sin^2(pi/2 * x / peak_slip)                 for x <= peak_slip
    b(x) = cos^2(pi/2 * (x - peak_slip) / (1 - peak_slip))   for peak_slip < x < 1
    b(x) = 0                                           for x >= 1

b is C1 (zero slope at 0, at the peak and at 1), so the per-step coefficient has no kinks for the
solver to chatter on. A wheel driven past the peak slides into the falling branch and keeps
spinning up, which is the runaway the paper's estimator is there to catch.
"""

from __future__ import annotations

import math

SLIP_EPSILON = 0.01  # m/s: rim speeds below this give slip 0 (eq. (6) is 0/0 at standstill)


def friction_coefficient(slip: float, peak_mu: float, sliding_mu: float, peak_slip: float) -> float:
    """Friction limit at slip ratio `slip` (sign ignored: driving and braking grip alike)."""
    x = abs(slip)
    if x <= peak_slip:
        b = math.sin(0.5 * math.pi * x / peak_slip) ** 2
    elif x < 1.0:
        b = math.cos(0.5 * math.pi * (x - peak_slip) / (1.0 - peak_slip)) ** 2
    else:
        b = 0.0
    return sliding_mu + (peak_mu - sliding_mu) * b


def slip_ratio(rim_speed: float, ground_speed: float) -> float:
    """The paper's eq. (6), S = (r w - v) / (r w), guarded and clipped to [-1, 1].

    Below SLIP_EPSILON of rim speed the ratio is undefined (0/0 at rest) and noisy; it is defined
    as 0 there, which the friction curve maps to sliding grip, right for a locked, skidding wheel.
    Clipping to [-1, 1] keeps a wheel pushed faster than it turns (S -> -inf) on the same scale.
    """
    if abs(rim_speed) < SLIP_EPSILON:
        return 0.0
    return max(-1.0, min(1.0, (rim_speed - ground_speed) / rim_speed))
