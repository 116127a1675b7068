"""The unit one monitor watches: its commissioned baseline, or its commissioning under way.

A unit is known by its serial. A serial the store has a baseline for is diagnosed against it;
a serial it has never seen is diagnosed against the tolerance prior and, with auto-commissioning,
commissioned on its first diagnosable windows. Commissioning by service does the same on demand,
for a new unit or after maintenance, and is not refused for wear: the maintainer knows the unit.

Once commissioned, the unit's first healthy operational windows (its first minutes of ordinary
operation) refine the baseline for operational diagnosis (core.diagnosis.commissioning
.operational_baseline); a new commissioning starts that again.

While it collects windows, each is diagnosed against the prior (core.diagnosis.commissioning takes
that prior out again when it combines them); the health published meanwhile is the uncommissioned
unit's, with its wider intervals. Pure: no rclpy.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field, replace

from ehafdi_monitor.core.diagnosis.commissioning import (
    COMMISSION_WINDOWS,
    OPERATIONAL_PASSES,
    CommissioningError,
    WindowEstimate,
    commission,
    commissionable,
    operational_baseline,
    operational_evidence,
    worn_reason,
)
from ehafdi_monitor.core.diagnosis.unit import UnitModel

AUTOMATIC, SERVICE = "automatic", "service"
ATTEMPT_FACTOR = 3       # windows a commissioning may see for each one it needs before giving up


@dataclass(frozen=True)
class CommissioningOutcome:
    """What one window did to the commissioning: a new baseline, a refusal, or nothing yet."""

    baseline: UnitModel | None = None
    refused: str = ""         # why no baseline was made (the commissioning stops)


@dataclass
class UnitState:
    """One unit: its baseline (None: not commissioned) and the commissioning in progress, if any."""

    serial: str
    prior: UnitModel                         # the tolerance prior, with this serial
    baseline: UnitModel | None = None
    baseline_time_s: float = math.nan        # window time of the baseline's last window (ROS clock)
    needed: int = COMMISSION_WINDOWS
    collecting: list | None = None           # WindowEstimates while commissioning, else None
    started_by: str = ""                     # AUTOMATIC or SERVICE
    seen: int = 0                            # windows the commissioning has looked at
    refused: str = ""                        # why the last commissioning made no baseline
    history: list = field(default_factory=list)   # (kind, detail) of what happened, for the store
    operational: list = field(default_factory=list)   # evidence of healthy operational windows since commissioning

    @classmethod
    def of(cls, serial: str, prior: UnitModel, baseline: UnitModel | None = None, baseline_time_s: float = math.nan,
           needed: int = COMMISSION_WINDOWS) -> "UnitState":
        return cls(serial, replace(prior, serial=serial), baseline, baseline_time_s, needed)

    @property
    def commissioned(self) -> bool:
        return self.baseline is not None

    @property
    def commissioning(self) -> bool:
        return self.collecting is not None

    @property
    def done(self) -> int:
        return len(self.collecting) if self.collecting is not None else 0

    def unit(self) -> UnitModel:
        """What the next window is diagnosed against: the prior while commissioning (the
        windows' information is combined against it), else the baseline, else the prior."""
        if self.baseline is not None and not self.commissioning:
            return self.baseline
        return self.prior

    def start(self, by: str) -> str:
        """Begin (or begin again) collecting windows; what it says to the one who asked."""
        again = self.commissioning
        self.collecting, self.started_by, self.seen, self.refused = [], by, 0, ""
        self.history.append(("commissioning_started", f"{by}; {self.needed} windows"))
        what = "restarted" if again else "started"
        return (f"commissioning of unit {self.serial} {what}: its next {self.needed} diagnosable windows, "
                f"diagnosed meanwhile against its tolerances")

    def cancel(self, why: str) -> None:
        if self.commissioning:
            self.collecting = None
            self.history.append(("commissioning_cancelled", why))

    def take(self, diagnosis, since_iso: str = "", window_time_s: float = math.nan,
             model_id: str = "") -> CommissioningOutcome:
        """One diagnosed window while commissioning (anything else: nothing to do). Windows the
        two-fault model does not fit are skipped; after ATTEMPT_FACTOR times the needed windows
        without enough of them, commissioning stops, refused."""
        if not self.commissioning or diagnosis is None:
            return CommissioningOutcome()
        self.seen += 1
        if commissionable(diagnosis):
            try:
                self.collecting.append(WindowEstimate.of_diagnosis(diagnosis))
            except CommissioningError:
                pass
        if self.done >= self.needed:
            return self._finish(since_iso or utc_now_iso(), window_time_s, model_id)
        if self.seen >= ATTEMPT_FACTOR * self.needed:
            return self._refuse(f"only {self.done} of {self.seen} windows fitted the unit's model "
                                f"({self.needed} needed)")
        return CommissioningOutcome()

    @property
    def learning_operation(self) -> bool:
        """The baseline is commissioned and not yet refined by operational windows: once after step
        tests, in OPERATIONAL_PASSES passes when commissioned on operation alone (from the wide
        tolerance prior, one linearised step is not enough)."""
        if self.baseline is None or self.commissioning:
            return False
        return self.baseline.operational_passes < self._passes_needed()

    def _passes_needed(self) -> int:
        on_operation = self.baseline is not None and self.baseline.notes.get("commissioned_on") == "operation"
        return OPERATIONAL_PASSES if on_operation or self.commissioning else 1

    def take_operational(self, diagnosis, since_iso: str = "", window_time_s: float = math.nan,
                         model_id: str = "") -> CommissioningOutcome:
        """One operational window: after commissioning, its evidence kept until `needed` healthy
        windows refine the baseline; while a commissioning has had no step window, the same many
        commission the unit on operation alone (its tolerance prior refined). The new baseline is
        in the outcome."""
        evidence = operational_evidence(diagnosis) if (self.learning_operation or self.commissioning) else None
        if evidence is None:
            return CommissioningOutcome()
        if self.commissioning and self.done:
            return CommissioningOutcome()        # step windows commission this unit
        self.operational.append(evidence)
        if len(self.operational) < self.needed:
            return CommissioningOutcome()
        basis = self.baseline if not self.commissioning else replace(
            self.prior, commissioned=True, since=since_iso or utc_now_iso(), model_id=model_id,
            notes={"commissioned_on": "operation"})
        try:
            refined = operational_baseline(basis, self.operational)
        except CommissioningError as error:
            self.operational = []
            self.history.append(("operational_baseline_refused", str(error)))
            return CommissioningOutcome(refused=str(error))
        self.operational = []
        if self.commissioning:
            self.baseline, self.baseline_time_s, self.collecting = refined, window_time_s, None
            self.history.append(("commissioned", f"{self.started_by}; {refined.operational_windows} operational "
                                                 "windows, no step test"))
        else:
            self.baseline = refined
            self.history.append(("operational_baseline", f"{refined.operational_windows} operational windows"))
        return CommissioningOutcome(baseline=refined)

    def _finish(self, since_iso: str, window_time_s: float, model_id: str) -> CommissioningOutcome:
        try:
            baseline = commission(self.collecting, self.prior, self.serial, since_iso, model_id)
        except CommissioningError as error:
            return self._refuse(str(error))
        if self.started_by == AUTOMATIC:
            worn = worn_reason(baseline)
            if worn:
                return self._refuse(worn)
        self.baseline, self.baseline_time_s, self.collecting = baseline, window_time_s, None
        self.operational = []
        self.history.append(("commissioned", f"{self.started_by}; {baseline.windows} windows"))
        return CommissioningOutcome(baseline=baseline)

    def _refuse(self, why: str) -> CommissioningOutcome:
        self.collecting, self.refused = None, why
        self.history.append(("commissioning_refused", why))
        return CommissioningOutcome(refused=why)

    def text(self) -> str:
        """The unit's state in a few words, for /diagnostics."""
        if self.commissioning:
            return f"commissioning {self.done}/{self.needed}"
        if self.baseline is not None:
            passes = self.baseline.operational_passes
            operation = (f"; refined by {self.baseline.operational_windows} operational windows" if passes else "") + (
                f"; operational baseline pass {passes + 1}/{self._passes_needed()}: {len(self.operational)}/{self.needed}"
                if self.operational else "")
            return f"commissioned since {self.baseline.since} on {self.baseline.windows} windows{operation}"
        if self.refused:
            return f"not commissioned: {self.refused}"
        return "not commissioned: faults counted from the design, within the unit's tolerances"

    def drain_history(self) -> list:
        out, self.history = self.history, []
        return out


def utc_now_iso() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


__all__ = ["AUTOMATIC", "SERVICE", "ATTEMPT_FACTOR", "CommissioningOutcome", "UnitState", "utc_now_iso"]
