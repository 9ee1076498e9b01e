"""The descent close in, kept to where the camera still sees the pad: a pure rule.

A gimbal-stabilised camera looking straight down with a full cone of ``fov`` sees, at a height h
above the pad, a disc of radius

    R(h) = h tan(fov / 2)

about its axis (0.35 m at 0.6 m for 60°). The pad leaves the view once the drone's horizontal offset
from it exceeds R(h), and in turbulence that offset is the loop's tracking error, 0.1-0.3 m close in
(docs/precision_landing.md, "The view close in"): R(h) shrinks as the drone sinks, the error does
not. The rule compares the offset the filter expects, with its spread, to R(h):

    m = |ŝ_h| + K_SIGMA σ_h,   σ_h the largest σ of the relative filter's horizontal offset,

and while the drone is above the camera's blind zone:

- m > HOLD_SHARE R(h): the descent holds its height (the loop re-centres the drone under a view that
  no longer shrinks);
- m > CLIMB_SHARE R(h): it climbs at CLIMB_RATE (the view grows by tan(fov/2) per metre);
- the sink resumes once m < RESUME_SHARE R(h).

A hold must end (the landing has a clock, and waiting only lets the pad wander): after
``HOLD_BUDGET`` s of holding and climbing in one landing, the rule lets the descent go on. Nor does
it act below ``floor`` (FLOOR_BLIND × the blind zone's height): a view that narrow (R = 0.26 m at
0.45 m, 60°) is within the loop's error in calm air too, and hovering there in steady wind lost the
pad and touched down 0.77-0.93 m off its centre (seeds 9 and 21, against 0.09 m without the hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

HOLD_SHARE = 0.7      # of R(h): hold the height beyond it
CLIMB_SHARE = 0.9     # of R(h): climb beyond it
RESUME_SHARE = 0.5    # of R(h): sink again below it
K_SIGMA = 2.0         # σ of the filter's horizontal offset added to its mean
CLIMB_RATE = 0.3      # m/s: the view grows by tan(fov/2) × 0.3 m per second
HOLD_BUDGET = 3.0     # s of hold and climb per landing, at most
FLOOR_BLIND = 2.0     # × the blind zone's height: the rule's floor

SINK, HOLD, CLIMB = "sink", "hold", "climb"


def view_radius(height: float, fov_deg: float) -> float:
    """R(h): the radius (m) of the disc about the camera's axis seen from ``height`` m above the pad."""
    return max(height, 0.0) * math.tan(math.radians(fov_deg) / 2.0)


def view_share(offset: float, sigma: float, height: float, fov_deg: float) -> float:
    """m / R(h): how far towards the edge of the view the pad is expected, with K_SIGMA σ of margin
    (inf at or below the pad)."""
    radius = view_radius(height, fov_deg)
    return (offset + K_SIGMA * sigma) / radius if radius > 0.0 else math.inf


@dataclass
class ViewHold:
    """The rule's state over one landing: the mode in force and the hold time spent."""

    fov_deg: float
    floor: float = 0.0          # m: below it the descent goes on (the view there is too narrow to wait for)
    mode: str = SINK
    spent: float = 0.0          # s held or climbed in this landing
    t_last: float | None = None

    def reset(self) -> None:
        """A new landing: a fresh budget."""
        self.mode, self.spent, self.t_last = SINK, 0.0, None

    def pause(self) -> None:
        """Not descending on a tracked pad (the σ rule's hold, a loss): the descent's own sink, the
        budget spent so far kept."""
        self.mode, self.t_last = SINK, None

    def step(self, t: float, offset: float, sigma: float, height: float) -> str:
        """The mode at t for the filter's horizontal offset ``offset`` (m) and its σ ``sigma`` (m) at
        ``height`` m above the pad: SINK, HOLD or CLIMB."""
        if self.t_last is not None and self.mode != SINK:
            self.spent += max(t - self.t_last, 0.0)
        self.t_last = t
        if self.spent >= HOLD_BUDGET or height < self.floor:
            self.mode = SINK
            return self.mode
        share = view_share(offset, sigma, height, self.fov_deg)
        if share > CLIMB_SHARE:
            self.mode = CLIMB
        elif share > HOLD_SHARE:
            self.mode = CLIMB if self.mode == CLIMB else HOLD   # a climb goes on until the pad is well inside
        elif share >= RESUME_SHARE and self.mode != SINK:
            self.mode = HOLD
        else:
            self.mode = SINK
        return self.mode

    @property
    def sink(self) -> float | None:
        """The reference's sink the mode asks (m/s; negative: a climb), or None: the descent's own."""
        return None if self.mode == SINK else 0.0 if self.mode == HOLD else -CLIMB_RATE
