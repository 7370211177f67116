"""The plant's loop latency in realtime: from a tick's outputs leaving to the last reply of that tick
arriving (every drive command), the figure that says how much of the control period the stack
leaves to the loop."""

from __future__ import annotations

import statistics
from typing import Any

KEEP_OPEN = 1000  # ticks still waiting for replies; older ones are counted missed, not kept forever


class LoopLatency:
    def __init__(self, replies: int, period_s: float) -> None:
        self.replies = replies
        self.period_s = period_s
        self.sent: dict[int, float] = {}
        self.got: dict[int, int] = {}
        self.latencies: list[float] = []
        self.published = 0

    def sent_at(self, tick: int, t: float) -> None:
        self.published += 1
        self.sent[tick] = t
        if len(self.sent) > KEEP_OPEN:
            oldest = min(self.sent)
            del self.sent[oldest]
            self.got.pop(oldest, None)

    def arrived(self, tick: int, t: float) -> None:
        if tick not in self.sent:
            return
        n = self.got.get(tick, 0) + 1
        if n < self.replies:
            self.got[tick] = n
            return
        self.latencies.append(t - self.sent.pop(tick))
        self.got.pop(tick, None)

    def summary(self) -> dict[str, Any]:
        """p50/p99/max in microseconds; a tick is missed when its replies were not all in before the
        next tick (latency over one period) or never came."""
        lat = sorted(self.latencies)
        late = sum(1 for x in lat if x > self.period_s)
        out: dict[str, Any] = {"ticks": self.published, "complete": len(lat), "period_us": self.period_s * 1e6}
        out["missed_deadlines"] = late + max(0, self.published - len(lat) - len(self.sent))
        if lat:
            out["p50_us"] = statistics.median(lat) * 1e6
            out["p99_us"] = lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1e6
            out["max_us"] = lat[-1] * 1e6
        return out
