"""How fast the body stops swinging after each wheel group climbs: the pitch rate's ring-down.

The pitch itself settles to a new level after a group climbs (the body sits on two heights), and
a well-damped linkage creeps to it without swinging; what rings is the rate. So the measure is the
pitch rate's envelope: from its largest swing while the group climbs, how long until it stays under
10 % of that swing, up to the moment the next group meets the face (which swings the body again).
Targets and figures: docs/vehicle.md, Links.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SEARCH_S = 0.4  # the group's largest swing is looked for this close to the moment it is up
FRACTION = 0.1


def ring_down_s(t: Sequence[float], pitch: Sequence[float], up_s: float, until_s: float) -> float:
    """Seconds from the largest pitch-rate swing within SEARCH_S of `up_s` until |rate| stays below
    FRACTION of it, looked at up to `until_s`; inf if it never does in that window."""
    tt, rate = np.asarray(t, dtype=float), np.gradient(np.asarray(pitch, dtype=float), np.asarray(t, dtype=float))
    near = np.flatnonzero(np.abs(tt - up_s) <= SEARCH_S)
    if not len(near):
        return float("inf")  # nothing recorded near the moment: nothing can be said to have settled
    i0 = near[np.argmax(np.abs(rate[near]))]
    after = np.flatnonzero((tt >= tt[i0]) & (tt <= until_s))
    loud = after[np.abs(rate[after]) >= FRACTION * abs(rate[i0])]
    if not len(after) or loud[-1] == after[-1]:
        return float("inf")  # still swinging when the window closes
    return float(tt[loud[-1]] - tt[i0])
