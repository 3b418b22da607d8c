"""How good the MAVLink link to the vehicle is: delay and loss, measured (sans-I/O).

    q = LinkQuality()
    q.on_frame(seq, now)           every accepted frame from the vehicle (its MAVLink seq)
    q.loss -> float                the share of the vehicle's frames lost, recently (0..1)
    q.one_way_s(clock) -> float    the delay of one leg, s: half the median TIMESYNC round trip
    q.summary(clock) -> dict       for the daemon's "figures" event

Loss is counted from the frames' sequence numbers, as the MAVLink C library's
``packet_rx_drop_count``: a frame whose seq is ``k`` past the one expected means ``k`` frames
were lost. Over UDP a frame can also arrive late (jitter reorders): a seq more than half the
range behind (mod 256) is a late frame, counted as received and taken off the lost count, not
as 255 losses. The rate is over the last ``window`` frames expected (an exponential average),
so a burst fades in a few seconds at telemetry rates. Only the vehicle-to-us leg can be
counted; the other is taken to be as lossy (one radio, one cable; loopback faults in the SITL
are symmetric).

The delay is the median round trip of the TIMESYNC samples (protocol/timesync.py) over two:
the minimum filter there sets the clock offset (its error is at most rtt/2); here the typical
leg is wanted (the setpoint's age when it lands), and the median is not fooled by one fast
reply under jitter.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.timesync import TimeSync

SEQ_RANGE = 256


@dataclass
class LinkQuality:
    window: float = 100.0  # frames expected: the averaging length of ``loss``
    loss: float = 0.0  # recent share of frames lost
    received: int = 0
    lost: int = 0  # frames never seen (net of late arrivals)
    _expect: int | None = None  # the next seq

    def on_frame(self, seq: int, now: float) -> None:
        self.received += 1
        if self._expect is None:
            self._expect = (seq + 1) % SEQ_RANGE
            return
        gap = (seq - self._expect) % SEQ_RANGE
        if gap > SEQ_RANGE // 2:  # behind what was expected: a late (reordered) frame
            if self.lost > 0:
                self.lost -= 1
                self._average(received=1, lost=-1)
            return
        self.lost += gap
        self._expect = (seq + 1) % SEQ_RANGE
        self._average(received=1, lost=gap)

    def _average(self, received: int, lost: int) -> None:
        """Each expected frame moves ``loss`` 1/window of the way to 1 (lost) or 0 (seen)."""
        a = 1.0 / self.window
        for _ in range(max(lost, 0)):
            self.loss += a * (1.0 - self.loss)
        if lost < 0:  # a late frame: undo one loss
            self.loss = max(self.loss - a, 0.0)
            return
        for _ in range(received):
            self.loss -= a * self.loss

    @staticmethod
    def one_way_s(clock: TimeSync) -> float | None:
        rtts = sorted(r for r, _ in clock.samples)
        if not rtts:
            return None
        n = len(rtts)
        median = rtts[n // 2] if n % 2 else 0.5 * (rtts[n // 2 - 1] + rtts[n // 2])
        return 0.5 * median

    def summary(self, clock: TimeSync) -> dict:
        d = self.one_way_s(clock)
        return {"loss": round(self.loss, 3), "one_way_ms": None if d is None else
                round(d * 1e3, 1), "received": self.received, "lost": self.lost}


@dataclass(frozen=True)
class SlowDown:
    """The speed cap a poor link asks for (docs/decisions.md "A poor MAVLink link").

    The loop's dead time is tau = 2 d + loss * gap_s: the round trip (a pose is d old when it
    is read, the setpoint d old when it lands: both are predicted, but every model error grows
    over them) plus the extra age a lost frame costs, on average. Beyond ``tau_ok_s`` the cap
    keeps the distance flown over the dead time at what it was there, v tau <= v_max tau_ok:

        cap = v_max                                  tau <= tau_ok
              max(v_max tau_ok / tau, v_min)          otherwise, down to a 0.1 m/s step

    tau_ok is set past the issue's 20 % loss and 50 ms a leg (tau 0.12 s): there the setpoint
    predicted over the way back holds the margin by itself, and capping at ~1 m/s only made
    the flight 40 % longer and, slow, let the cover pull take the vehicle closer to the wall
    (measured: docs/decisions.md). The step keeps the MPC's rows (and its loaded problem)
    unchanged while the loss estimate wanders."""

    tau_ok_s: float = 0.15  # s: the dead time the prediction covers on its own (measured)
    gap_s: float = 0.1  # s: the age one lost frame adds (a guidance tick)
    v_min: float = 1.0  # m/s: never slower (slow, the cover pull dominates the goal's)
    step: float = 0.1  # m/s

    def cap(self, v_max: float, one_way_s: float | None, loss: float) -> float:
        if one_way_s is None:
            return v_max
        tau = 2.0 * one_way_s + loss * self.gap_s
        if tau <= self.tau_ok_s:
            return v_max
        v = max(v_max * self.tau_ok_s / tau, self.v_min)
        return min(v_max, max(self.step * int(v / self.step), self.v_min))
