"""Slip-dependent wheel-ground friction and the slip ratio it depends on.

Bullet's Coulomb contact has static = kinetic friction, so a spinning wheel would keep all its
traction and no traction controller could ever show a gain. The sim therefore sets each wheel's
friction limit every physics step from that wheel's current slip (docs/vehicle.md, Contact model).

The curve is the *adhesion limit* at a slip ratio: the most traction per unit normal load the
contact can pass at that slip. Up to `peak_slip` the contact is in the stick region (Bullet's rigid
contact holds any force below its limit, which stands for the tyre's elastic low-slip branch), so
the limit is the peak: a rolling or stalled wheel has the most grip, never the sliding value. Past
the peak the contact slides and the limit falls along Burckhardt's curve for dry concrete
(Burckhardt 1993; Kiencke and Nielsen, Automotive Control Systems, 2005, table 7.1),

    B(s) = c1 (1 - exp(-c2 s)) - c3 s,     c1 = 1.1973, c2 = 25.168, c3 = 0.5373,

mapped so that its peak lands on (peak_slip, peak_mu) and its value at full slip on (1, sliding_mu):
the shape is the literature's, the vehicle file sets the rubber's peak and sliding values. B has
zero slope at its peak, so the limit is C1 there and the solver sees no kink.
"""

from __future__ import annotations

import math

# Burckhardt's dry-concrete coefficients and where its peak lies (dB/ds = 0).
C1, C2, C3 = 1.1973, 25.168, 0.5373
S_B = math.log(C1 * C2 / C3) / C2


def burckhardt(s: float) -> float:
    """Burckhardt's friction-slip curve for dry concrete, as published."""
    return C1 * (1.0 - math.exp(-C2 * s)) - C3 * s


B_PEAK, B_FULL = burckhardt(S_B), burckhardt(1.0)
# m/s: below this rim speed eq. (6)'s denominator is held here, so a creeping or stalled rim reads a
# small slip instead of 0/0 or 100 % (0.01 m/s of creep against a standing ground reads 0.2).
SLIP_SPEED_FLOOR = 0.05


def friction_coefficient(slip: float, peak_mu: float, sliding_mu: float, peak_slip: float) -> float:
    """Adhesion limit at slip ratio `slip` (sign ignored: driving and braking grip alike)."""
    x = abs(slip)
    if x <= peak_slip:
        return peak_mu
    if x >= 1.0:
        return sliding_mu
    u = S_B + (x - peak_slip) * (1.0 - S_B) / (1.0 - peak_slip)
    return sliding_mu + (peak_mu - sliding_mu) * (burckhardt(u) - B_FULL) / (B_PEAK - B_FULL)


def slip_ratio(rim_speed: float, ground_speed: float) -> float:
    """The paper's eq. (6), S = (r w - v) / (r w), regularised at low speed and clipped to [-1, 1].

    The denominator is at least SLIP_SPEED_FLOOR (keeping the rim speed's sign), so S is defined at
    rest (0) and a slowly creeping rim is not "100 %". Clipping keeps a wheel pushed faster than it
    turns (S -> -inf) on the same scale.
    """
    denom = math.copysign(max(abs(rim_speed), SLIP_SPEED_FLOOR), rim_speed if rim_speed else 1.0)
    return max(-1.0, min(1.0, (rim_speed - ground_speed) / denom))
