"""The lockstep's round trips: one per run of ticks without guidance input, not one per tick.

Between its inputs (a GPS fix, the aircraft's broadcasts, a battery status) the guidance service's
setpoints are a deterministic function of what it already knows. The drone SITL owns the schedule of
every one of those inputs, so at tick k it sends, in one datagram, the inputs of tick k followed by
the tick markers of k, k+1, …, k+n−1, where k+n is the next tick at which it will have anything for
the guidance service (or n = MAX_AHEAD). A marker keeps its meaning — "every input of this tick has
been sent" — so the guidance service handles the markers one after the other exactly as it would
have handled them one per round trip, and answers all of them in one datagram, each setpoint
stamped with its own tick. The drone flies them without asking again. The verdict is therefore the
one of the one-tick lockstep and of the in-process loop, for the same seed.

Loss: the drone repeats the markers of the ticks it still has no setpoint for; the guidance service
answers a marker of a tick it already answered with the same setpoint (:class:`Answers`), so a lost
request or a lost answer costs one retry. Setpoints for ticks the drone did not ask for, or has
flown, are stale (:class:`Ahead`). When to repeat is TCP's retransmission timer (RFC 6298,
:class:`RetryTimer`): the smoothed round trip plus four times its deviation, at least a floor,
doubled at each repeat of the same request, and measured only on requests answered without one
(Karn's rule). A fixed short timeout repeats every request whose answer is merely late — on a
loaded machine most of them — and each repeat is answered again.

Pure bookkeeping: no sockets, no clocks, no MAVLink (times are passed in). The drone uses
:func:`span`, :class:`Ahead` and :class:`RetryTimer`, the guidance service :class:`Answers`.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable

MAX_AHEAD = 25   # ticks per request (0.5 s at 50 Hz): bounds the guidance's work past a verdict and the datagram size


def span(k: int, input_due: Callable[[int], bool], max_ahead: int = MAX_AHEAD) -> list[int]:
    """The ticks to ask for at tick ``k``: k itself, then each following tick while
    ``input_due(tick)`` is False, at most ``max_ahead`` in all. ``input_due`` must be True at every
    tick at which the drone has something for the guidance service (it may be True more often: a
    shorter span costs a round trip, never a different setpoint); it is asked about each tick once,
    in order, across calls."""
    ticks = [k]
    while len(ticks) < max_ahead and not input_due(ticks[-1] + 1):
        ticks.append(ticks[-1] + 1)
    return ticks


class Ahead:
    """The drone's side: the ticks of its last request and the setpoints received for them."""

    def __init__(self):
        self.asked: list[int] = []
        self._got: dict[int, object] = {}

    def ask(self, ticks: list[int]) -> None:
        """A new request: ``ticks`` in increasing order."""
        self.asked = list(ticks)
        self._got = {}

    def covers(self, tick: int) -> bool:
        """Whether ``tick`` belongs to the request in flight (its inputs went out with it)."""
        return tick in self.asked

    def missing(self) -> list[int]:
        """Asked ticks without a setpoint yet, in order: the markers to repeat."""
        return [k for k in self.asked if k not in self._got]

    def offer(self, tick: int, setpoint) -> bool:
        """Keep ``setpoint`` if it answers an asked, unflown tick; False means stale."""
        if tick not in self.asked or tick in self._got:
            return False
        self._got[tick] = setpoint
        return True

    def get(self, tick: int):
        return self._got.get(tick)

    def flown(self, tick: int) -> None:
        """``tick`` and the ticks before it are done with: their setpoints, late or not, are stale."""
        asked, got = self.asked, self._got
        while asked and asked[0] <= tick:   # asked in order, and every setpoint kept is for an asked tick
            got.pop(asked.pop(0), None)


class Answers:
    """The guidance service's side: its answers to the recent ticks, to repeat when asked again."""

    def __init__(self, keep: int = 2 * MAX_AHEAD):
        self.keep = keep
        self._by_tick: OrderedDict[int, object] = OrderedDict()

    def add(self, tick: int, answer) -> None:
        self._by_tick[tick] = answer
        while len(self._by_tick) > self.keep:
            self._by_tick.popitem(last=False)

    def get(self, tick: int):
        return self._by_tick.get(tick)


class RetryTimer:
    """When to repeat a request not yet answered (RFC 6298's retransmission timer, in wall seconds).

    ``timeout()`` is SRTT + 4·RTTVAR, at least ``floor`` and at most ``ceiling``, before any round
    trip ``floor``; ``backoff()`` doubles it (up to ``ceiling``) after each repeat, and the next
    measured round trip resets it. ``answered(rtt, repeated)`` takes a round trip into the estimate
    unless the request was repeated (its answer may be to either copy: Karn's rule).
    """

    ALPHA, BETA, K = 1 / 8, 1 / 4, 4

    def __init__(self, floor: float, ceiling: float):
        self.floor, self.ceiling = float(floor), float(ceiling)
        self.srtt: float | None = None
        self.rttvar = 0.0
        self._backoff = 1.0

    def timeout(self) -> float:
        base = self.floor if self.srtt is None else max(self.floor, self.srtt + self.K * self.rttvar)
        return min(self.ceiling, base * self._backoff)

    def backoff(self) -> None:
        self._backoff = min(2.0 * self._backoff, self.ceiling / self.floor)

    def answered(self, rtt: float, repeated: bool) -> None:
        self._backoff = 1.0
        if repeated:
            return
        if self.srtt is None:
            self.srtt, self.rttvar = rtt, rtt / 2
        else:
            self.rttvar += self.BETA * (abs(self.srtt - rtt) - self.rttvar)
            self.srtt += self.ALPHA * (rtt - self.srtt)
