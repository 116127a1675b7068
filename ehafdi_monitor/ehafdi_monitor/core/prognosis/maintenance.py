"""Maintenance actions: what a maintainer did to a unit, and which trends start anew for it.

  filter_replaced         the first-stage filter: the clogging trend starts a new segment
  torque_motor_replaced   the gain-loss trend starts a new segment
  servovalve_replaced     both trends start new segments, and the unit is commissioned again
                          (its baseline was the old servovalve's: its feedback wire, its flow gain)
  unit_replaced           another unit, under its new serial: diagnosed against its tolerances
                          and commissioned as any unit never seen
  inspected               recorded only

Each is an event in the unit's history ("maintenance", its detail the action's words, then the
note), from which a restarted monitor knows which trends began anew and when.
Pure: no rclpy.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# the action codes of ehafdi_msgs/srv/RecordMaintenance, in order
ACTIONS = ("filter_replaced", "torque_motor_replaced", "servovalve_replaced", "unit_replaced", "inspected")
FAULTS_RESET = {"filter_replaced": ("clogging",), "torque_motor_replaced": ("gain_loss",),
                "servovalve_replaced": ("clogging", "gain_loss"), "unit_replaced": (), "inspected": ()}
RECOMMISSION = ("servovalve_replaced",)
MAX_NOTE_CHARS = 1000
SERIAL_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.:/-]{0,63}"   # a unit_serial parameter's, not empty


@dataclass(frozen=True)
class Maintenance:
    """One maintenance action on the unit, as checked by maintenance()."""

    action: str                 # one of ACTIONS
    note: str = ""
    new_unit_serial: str = ""   # unit_replaced only

    @property
    def faults_reset(self) -> tuple:
        return FAULTS_RESET[self.action]

    @property
    def recommission(self) -> bool:
        return self.action in RECOMMISSION

    def detail(self) -> str:
        """The history event's detail: 'servovalve replaced: <note>', 'unit replaced by SN2: ...'."""
        what = self.action.replace("_", " ")
        if self.action == "unit_replaced":
            what += f" by {self.new_unit_serial}"
        return f"{what}: {self.note}" if self.note else what


def maintenance(action_code: int, note: str = "", new_unit_serial: str = "", current_serial: str = "") -> Maintenance:
    """The action of a RecordMaintenance request, checked; ValueError says what is wrong."""
    if isinstance(action_code, bool) or not isinstance(action_code, int) or not 0 <= action_code < len(ACTIONS):
        raise ValueError(f"action {action_code!r}: one of " + ", ".join(f"{k} {a}" for k, a in enumerate(ACTIONS)))
    action = ACTIONS[action_code]
    note = str(note)
    if len(note) > MAX_NOTE_CHARS:
        raise ValueError(f"a note of {len(note)} characters: at most {MAX_NOTE_CHARS}")
    serial = str(new_unit_serial)
    if action == "unit_replaced":
        if not re.fullmatch(SERIAL_PATTERN, serial):
            raise ValueError(f"unit_replaced needs the new unit's serial (new_unit_serial, {SERIAL_PATTERN}), "
                             f"got {serial!r}")
        if serial == current_serial:
            raise ValueError(f"unit_replaced by {serial!r}: that is the unit on the actuator now")
    elif serial:
        raise ValueError(f"new_unit_serial is for unit_replaced only, not {action}")
    return Maintenance(action, note, serial)


def faults_reset_by(detail: str) -> tuple:
    """The faults whose trends a stored maintenance event's detail (Maintenance.detail) restarted."""
    for action in ACTIONS:
        words = action.replace("_", " ")
        if detail == words or detail.startswith(words + ":") or detail.startswith(words + " by "):
            return FAULTS_RESET[action]
    return ()
