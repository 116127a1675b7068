"""When to publish the next sample block: simulated time paced against the wall clock.

Pure: the caller passes the wall time in, so every decision is testable with made-up times
(docs/disturbances.md §5 describes the policy).

- A block is due once its end is due: simulated time = anchor + real_time_factor x wall time.
- A small backlog (a late tick, a busy executor) is worked off in bursts of a few blocks.
- Overload: a backlog beyond CATCH_UP_S of wall time means the simulator (or the process it
  shares) cannot keep the factor; the anchor moves so it runs slower, without a gap, and the
  achieved factor says so.
- A stall (no tick for STALL_S: SIGSTOP, a debugger, a frozen VM): the missed time is skipped and
  the stream restarts at the wall clock, so stamps follow the clock again; the consumer sees a
  gap, which is the truth.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

STALL_S = 0.5             # no tick for this long (wall) is a stall, not a slow tick
CATCH_UP_S = 0.25         # wall seconds of backlog worked off in bursts; more is overload
MAX_BURST_BLOCKS = 5      # most blocks in one tick: a bigger burst can overflow the subscribers
MAX_BLOCK_RATE_HZ = 200.0  # blocks per wall second per topic: longer blocks above this
ACHIEVED_WINDOW_S = 2.0   # the achieved factor is measured over this much wall time


def effective_block_s(block_period_s: float, real_time_factor: float) -> float:
    """The block length actually published: block_period_s, or a whole multiple of it long enough
    that a topic carries at most MAX_BLOCK_RATE_HZ blocks per wall second."""
    multiple = max(1, math.ceil(real_time_factor / (MAX_BLOCK_RATE_HZ * block_period_s) - 1e-9))
    return block_period_s * multiple


def tick_period_s(block_s: float, real_time_factor: float) -> float:
    """How often to look at the clock: once per block of wall time, between 2 and 10 ms."""
    return min(max(block_s / real_time_factor, 0.002), 0.01)


@dataclass(frozen=True)
class Tick:
    blocks: int = 0            # blocks to publish now
    skipped_s: float = 0.0     # simulated seconds skipped after a stall (a gap in the stream)
    slowed_s: float = 0.0      # simulated seconds given up to overload (no gap: slower than asked)


class Pacer:
    """Paces blocks of block_s simulated seconds at real_time_factor against a wall clock."""

    def __init__(self, real_time_factor: float, block_s: float):
        self.real_time_factor = float(real_time_factor)
        self.block_s = float(block_s)
        self._anchor = None                 # (wall s, simulated s) of the pacing
        self._last_wall = None
        self._history: deque = deque()      # (wall s, simulated s published, net of skips)
        self.published_s = 0.0              # simulated seconds published
        self.lag_s = 0.0                    # simulated seconds due but not yet published
        self.stalls = 0
        self.skipped_s = 0.0
        self.slowed_s = 0.0

    @property
    def started(self) -> bool:
        return self._anchor is not None

    def due_s(self, wall_s: float) -> float:
        wall0, sim0 = self._anchor
        return sim0 + (wall_s - wall0) * self.real_time_factor

    def tick(self, wall_s: float, sim_s: float) -> Tick:
        """What to do at wall time wall_s with the stream at simulated time sim_s."""
        if self._anchor is None:           # the clock starts at the first tick
            self._anchor = (wall_s, sim_s)
            self._last_wall = wall_s
            self._history.append((wall_s, self.published_s))
            return Tick()
        stalled = wall_s - self._last_wall > STALL_S
        self._last_wall = wall_s
        backlog = int(math.floor((self.due_s(wall_s) - sim_s) / self.block_s + 1e-9))
        if stalled and backlog > 0:
            skipped = backlog * self.block_s
            self.stalls += 1
            self.skipped_s += skipped
            self.lag_s = self.due_s(wall_s) - sim_s - skipped
            return Tick(skipped_s=skipped)
        limit = max(MAX_BURST_BLOCKS, int(CATCH_UP_S * self.real_time_factor / self.block_s))
        slowed = 0.0
        if backlog > limit:                 # overload: run slower instead of bursting
            slowed = (backlog - limit) * self.block_s
            wall0, sim0 = self._anchor
            self._anchor = (wall0 + slowed / self.real_time_factor, sim0)
            self.slowed_s += slowed
            backlog = limit
        blocks = max(0, min(backlog, MAX_BURST_BLOCKS))
        self.lag_s = max(0.0, self.due_s(wall_s) - sim_s - blocks * self.block_s)
        return Tick(blocks=blocks, slowed_s=slowed)

    def published(self, wall_s: float, simulated_s: float) -> None:
        """Record simulated_s more seconds published at wall_s (for the achieved factor)."""
        self.published_s += simulated_s
        self._history.append((wall_s, self.published_s))
        while len(self._history) > 2 and self._history[1][0] <= wall_s - ACHIEVED_WINDOW_S:
            self._history.popleft()

    def achieved_factor(self, wall_s: float) -> float | None:
        """Simulated seconds published per wall second over the last ACHIEVED_WINDOW_S; None
        until a quarter of that window has passed.

        The span ends at the last publish while the next block is not yet due: read between two
        blocks, a stream on time would otherwise lose up to a block in the span (5 % for 100 ms
        blocks over 2 s). A stream late by more than a block counts its lateness."""
        if not self._history:
            return None
        wall0, sim0 = self._history[0]
        span = max(self._history[-1][0], wall_s - self.block_s / self.real_time_factor) - wall0
        if span < 0.25 * ACHIEVED_WINDOW_S:
            return None
        return (self.published_s - sim0) / span

    def set_factor(self, real_time_factor: float, wall_s: float, sim_s: float) -> None:
        """A new factor from now on, continuing from the stream's present simulated time."""
        self.real_time_factor = float(real_time_factor)
        if self._anchor is not None:
            self._anchor = (wall_s, sim_s)
        self._history.clear()
        self._history.append((wall_s, self.published_s))

    def set_block(self, block_s: float) -> None:
        self.block_s = float(block_s)
