"""The vehicle's clock against ours, from MAVLink TIMESYNC (111), sans-I/O.

    sync = TimeSync()
    msg = sync.request(mav, now)        a TIMESYNC with tc1 = 0, ts1 = our now (ns) to send
    sync.receive(msg, now)              the vehicle's reply: tc1 = its clock, ts1 = ours echoed
    sync.to_local(t_vehicle) -> float   a vehicle timestamp (s) on our clock (None: not synced)

The rule (shared/reference/px4-mavlink.md "Commands", as MAVROS and MAVSDK do it): a request
carries tc1 = 0 and ts1 = our time; the vehicle answers tc1 = its time, ts1 = ours. With the
reply arriving at ``now``, the round trip is rtt = now - ts1 and, if the two legs take as long,
the vehicle's clock read tc1 at our time ts1 + rtt / 2:

    offset = tc1 - (ts1 + now) / 2          (vehicle time = our time + offset)

Each sample's error is at most rtt / 2 (an asymmetric path), so samples with a short round
trip are worth more: the estimate is the offset of the shortest round trip among the last
``window`` samples (a minimum filter, robust to a queueing spike). A reply whose ts1 is not a
request of ours, or with a round trip beyond ``max_rtt``, is ignored and counted.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass
class TimeSync:
    period_s: float = 1.0  # how often ``due`` asks for a request
    window: int = 10  # samples the minimum filter keeps
    max_rtt: float = 0.5  # s: slower replies are ignored
    target: tuple[int, int] = (1, 1)
    samples: deque = field(default_factory=deque)  # (rtt, offset) s
    ignored: int = 0
    _asked: dict = field(default_factory=dict)  # ts1 (ns) -> True, the requests in flight
    _last_request: float = float("-inf")

    def due(self, now: float) -> bool:
        return now >= self.next_request()

    def next_request(self) -> float:
        return self._last_request + self.period_s

    def request(self, mav, now: float):
        """A TIMESYNC request stamped with ``now`` (s, our monotonic clock)."""
        ts1 = int(round(now * 1e9))
        self._asked[ts1] = True
        if len(self._asked) > 4 * self.window:  # forget requests that were never answered
            for k in list(self._asked)[: len(self._asked) - self.window]:
                del self._asked[k]
        self._last_request = now
        return mav.timesync_encode(0, ts1)

    def receive(self, msg, now: float) -> bool:
        """Take a TIMESYNC reply from the vehicle; True if it became a sample."""
        if msg.get_type() != "TIMESYNC" or msg.tc1 == 0:
            return False
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return False
        if self._asked.pop(int(msg.ts1), None) is None:
            self.ignored += 1
            return False
        ts1 = msg.ts1 * 1e-9
        rtt = now - ts1
        if not 0.0 <= rtt <= self.max_rtt:
            self.ignored += 1
            return False
        self.samples.append((rtt, msg.tc1 * 1e-9 - 0.5 * (ts1 + now)))
        while len(self.samples) > self.window:
            self.samples.popleft()
        return True

    @property
    def offset(self) -> float | None:
        """Vehicle time minus our time, s (None before the first sample)."""
        if not self.samples:
            return None
        return min(self.samples)[1]

    @property
    def rtt(self) -> float | None:
        """The shortest recent round trip, s: twice the bound on ``offset``'s error."""
        return min(self.samples)[0] if self.samples else None

    def to_local(self, t_vehicle: float) -> float | None:
        off = self.offset
        return None if off is None else t_vehicle - off
