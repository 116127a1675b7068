"""Confirmed fault levels: what /diagnostics and /fleet_health alarm on, steadier than one window.

A level is raised when `votes` of the last `windows` diagnosed windows put the fault at it or above
(3 of 5 by default: a jump from 0 to 3 is confirmed on its third window), and lowered only when
`votes` of them exclude the confirmed level, their 95 % upper bound below its boundary. A unit
that sits on a boundary names either level from window to window; its confirmed level rises
once and stays, since its intervals straddle the boundary and exclude neither side.

A window whose level is not named (before commissioning, a level less than 90 % probable)
votes the level of its 95 % lower bound up and that of its upper bound down: what its interval
says for certain. A window without a fault's estimate (the main-stage flow-gain loss where the
two-fault model fits) votes 0 for it. An `unknown` window does not vote: its model does not fit.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from ehafdi_monitor.core.diagnosis.levels import level_of_pct

CONFIRMATION_WINDOWS = 5
CONFIRMATION_VOTES = 3
FAULT_NAMES = ("clogging", "gain_loss", "flow_gain_loss")


@dataclass(frozen=True)
class Vote:
    """What one window says of one fault's level: at least `up`, at most `down`."""

    up: int
    down: int

    @classmethod
    def of_fault(cls, fault) -> "Vote":
        """A core.diagnosis.levels.FaultEstimate of a window (None: not estimated, so absent)."""
        if fault is None:
            return cls(0, 0)
        low = level_of_pct(fault.ci95_low_pct)
        up = fault.level if fault.named else low
        return cls(up, max(up, level_of_pct(fault.ci95_high_pct)))


def _excluding(recent, level: int) -> int:
    """How many of the windows exclude this level or above (their upper bound below it)."""
    return sum(v.down < level for v in recent)


def _kth_largest(values, k: int) -> int:
    ordered = sorted(values, reverse=True)
    return ordered[k - 1] if len(ordered) >= k else 0


class LevelConfirmation:
    """The confirmed level of each fault of one unit, window after window."""

    def __init__(self, windows: int = CONFIRMATION_WINDOWS, votes: int = CONFIRMATION_VOTES):
        check_confirmation(windows, votes)
        self.windows, self.votes = int(windows), int(votes)
        self.confirmed = dict.fromkeys(FAULT_NAMES, 0)
        self._recent = {name: deque(maxlen=self.windows) for name in FAULT_NAMES}

    def reset(self, faults=FAULT_NAMES) -> None:
        """Forget these faults' windows: a new unit, a new baseline, or a maintenance action."""
        for name in faults:
            self.confirmed[name] = 0
            self._recent[name].clear()

    def resize(self, windows: int, votes: int) -> None:
        """New counts; the confirmed levels stand, the windows kept are the latest that fit."""
        check_confirmation(windows, votes)
        self.windows, self.votes = int(windows), int(votes)
        self._recent = {name: deque(recent, maxlen=self.windows) for name, recent in self._recent.items()}

    def update(self, diagnosis) -> dict:
        """Take one diagnosed window (core.diagnosis.diagnoser.Diagnosis); the confirmed levels."""
        if not diagnosis.named:
            return dict(self.confirmed)
        faults = {**diagnosis.faults, "flow_gain_loss": diagnosis.flow_gain_loss}
        withheld = getattr(diagnosis, "withheld", {})
        for name in FAULT_NAMES:
            if name in withheld:      # the window told nothing of it: no vote either way
                continue
            recent = self._recent[name]
            recent.append(Vote.of_fault(faults.get(name)))
            level = self.confirmed[name]
            raised = _kth_largest((v.up for v in recent), self.votes)
            if raised > level:
                self.confirmed[name] = raised
            elif _excluding(recent, level) >= self.votes:
                # lowered to the highest level that fewer than `votes` windows exclude
                self.confirmed[name] = next(lower for lower in range(level - 1, -1, -1)
                                            if _excluding(recent, lower) < self.votes)
        return dict(self.confirmed)


def confirmation_problem(windows, votes) -> str:
    """Why these counts make no confirmation; '' when they do (1 <= votes <= windows <= 100)."""
    for name, value in (("confirmation_windows", windows), ("confirmation_votes", votes)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            return f"{name} must be a whole number, got {value!r}"
    if not 1 <= int(votes) <= int(windows) <= 100:
        return (f"confirmation needs 1 <= confirmation_votes <= confirmation_windows <= 100, "
                f"got {votes!r} of {windows!r}")
    return ""


def check_confirmation(windows, votes) -> None:
    """Raise ValueError where confirmation_problem says why."""
    problem = confirmation_problem(windows, votes)
    if problem:
        raise ValueError(problem)
