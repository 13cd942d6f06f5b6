"""The coordinator's liveness deadline: the state of each plan step must come in time.

The state of step k is awaited from the moment the coordinator starts waiting for it (the
input of step k-1 was sent, or the loop started): it is due ``τ / rate`` wall seconds later
(``rate``: the simulator's sim seconds per wall second) and, under sim time, at sim time
``kτ``. Late by :data:`STALE_AFTER` wall seconds it is *stale* (reported once). The run is
*stalled* once the state is late by ``grace`` wall seconds counted from the later of when it
was due and when the simulator was last *seen* (:meth:`Liveness.seen`: the coordinator sees the
simulator's publisher in its graph, which DDS keeps listed until the simulator's lease expires,
10 s after its last sign of life with the shipped profile), but never later than ``2 · grace``
after it was due (a simulator that is listed but silent, or a stranger publishing on its topic,
gets one more grace, no more); under sim time also once sim time passes ``kτ + τ``. So a dead
plant ends the run within ``τ/rate + 2·grace``, and a link to the plant cut for a while (shorter
than about the lease plus ``grace``, less the time DDS takes to find it again) does not. No
clock is read here: callers pass the times (wall: a monotonic clock, s; sim: s or ``None``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from .errors import ProblemError

__all__ = ["STALE_AFTER", "Lateness", "Liveness"]

#: Wall seconds after which an awaited state is reported stale.
STALE_AFTER = 1.0


@dataclass(frozen=True)
class Lateness:
    """What :meth:`Liveness.check` found: ``kind`` ``"stale"`` or ``"stalled"``, a one-line
    ``reason``."""

    kind: str
    reason: str


class Liveness:
    """The deadline of the next state for a plan of period ``tau`` (s) run at ``rate``
    (sim s per wall s), with ``grace`` wall seconds before the run is stalled."""

    def __init__(self, tau: float, rate: float, grace: float):
        if not (rate > 0 and grace > 0):
            raise ProblemError("parameters rate and liveness_grace must be > 0")
        self.tau, self.step_wall, self.grace = float(tau), float(tau) / float(rate), float(grace)
        self.awaited: Optional[tuple] = None  # (step k, wall s since)
        self.last_seen: Optional[float] = None  # wall s the simulator was last seen
        self.stale = False

    def expect(self, k: int, now: float) -> None:
        """Start awaiting the state of step ``k`` at wall time ``now``."""
        self.awaited, self.stale = (k, now), False

    def arrived(self) -> bool:
        """A state came: stop awaiting; whether it had been reported stale."""
        was_stale, self.awaited, self.stale = self.stale, None, False
        return was_stale

    def seen(self, now: float) -> None:
        """The simulator was seen (its publisher in the graph) at wall time ``now``."""
        self.last_seen = now if self.last_seen is None else max(self.last_seen, now)

    def check(self, now: float, sim_now: Optional[float] = None) -> Optional[Lateness]:
        """``stalled`` past the deadline, ``stale`` once when first late, else ``None``."""
        if self.awaited is None:
            return None
        k, since = self.awaited
        due = since + self.step_wall
        late = now - due
        start = due if self.last_seen is None else min(max(due, self.last_seen), due + self.grace)
        due_sim = k * self.tau
        if now - start > self.grace:
            head = f"no state of step {k} {late + self.step_wall:.1f} s (wall) after it was due to start"
            if start == due:
                why = f"deadline {self.step_wall + self.grace:.3g} s = τ/rate + liveness_grace"
            elif start < due + self.grace:
                why = (f"deadline: liveness_grace {self.grace:g} s after the simulator was last seen in the graph, "
                       f"{now - self.last_seen:.1f} s ago")
            else:
                why = (f"deadline {self.step_wall + 2 * self.grace:.3g} s = τ/rate + 2·liveness_grace: the simulator "
                       "is still listed in the graph (until its DDS lease expires) but sends nothing")
            return Lateness("stalled", f"{head} ({why})")
        if sim_now is not None and sim_now - due_sim > self.tau:
            return Lateness("stalled", f"sim time passed {due_sim + self.tau:g} s without the state of "
                            f"step {k} (due at {due_sim:g} s)")
        if late > STALE_AFTER and not self.stale:
            self.stale = True
            return Lateness("stale", f"stale: the state of step {k} is {late:.1f} s late (stalled "
                            f"{self.grace:g} s after it was due or the simulator was last seen)")
        return None
