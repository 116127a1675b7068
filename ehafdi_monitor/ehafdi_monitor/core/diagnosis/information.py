"""How much a window of any command can tell of each fault: the Fisher information of its jack
and spool records, from the model's closed-loop sensitivities under white sensor noise, and the
bound it sets on each fault's sigma (Cramer-Rao), with the gate that withholds a fault a window
cannot tell.

The sensitivities are those of the noise-free model flying the window's command from rest at its
first value, at the damage the unit is thought to have: what the fault does to the response, not
what the sensors' own noise excites in the loop (a record is rarely, bit for bit, the reading the
loop closed on). Information adds over windows, so a fault one window cannot see is seen over many.

Sensitivities, here and in the operational fit, run on a grid twice as coarse as the model's: a
band-limited command's response converges there to within a few per cent of its sensitivity,
at half the cost (docs/diagnosis.md §10).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ehafdi_physics import model
from ehafdi_physics.faults import fault_laws
from ehafdi_physics.parameters import EhaParameters

FAULTS = ("clogging", "gain_loss")
SENSITIVITY_STEP = 1e-3       # of each damage fraction: the response is linear over it, and a difference
                              # this large rides over the kernel's non-smooth events that a finer one
                              # reads as information (0.1 pp steps: within 2 % at any grid; 0.01 pp: up to 40 %)
GATE_SIGMA_PCT = 0.25         # a fault whose bound is wider is withheld: levels 5 pp wide stay nameable
SENSITIVITY_GRID = 2.0        # the sensitivities' largest integration step, in units of the model's


def on_sensitivity_grid(physics: EhaParameters) -> EhaParameters:
    """The physics with the sensitivities' largest integration step."""
    return dataclasses.replace(physics, time_step_s=physics.time_step_s * SENSITIVITY_GRID)


@dataclass(frozen=True)
class WindowInformation:
    """The window's Fisher information about (clogging, gain loss), per damage fraction squared,
    and each fault's bound sigma in percentage points (inf where the window says nothing of it)."""

    fisher: np.ndarray
    samples: int

    @property
    def bound_sigma_pct(self) -> dict:
        """sqrt of the diagonal of the inverse information: each fault with the other unknown."""
        f = self.fisher
        det = f[0, 0] * f[1, 1] - f[0, 1] * f[1, 0]
        if not (det > 1e-12 * max(f[0, 0] * f[1, 1], 1e-300)):
            # one direction unseen: a fault is bounded only where it alone carries information
            return {fault: (100.0 / math.sqrt(f[k, k]) if f[k, k] > 0 and abs(f[0, 1]) < 1e-6 * f[k, k] else math.inf)
                    for k, fault in enumerate(FAULTS)}
        return {"clogging": 100.0 * math.sqrt(f[1, 1] / det), "gain_loss": 100.0 * math.sqrt(f[0, 0] / det)}

    def __add__(self, other: "WindowInformation") -> "WindowInformation":
        return WindowInformation(self.fisher + other.fisher, self.samples + other.samples)


def window_information(physics: EhaParameters, command_m, rate_hz: float, clogging: float, gain_loss: float,
                       jack_sigma_m: float, spool_sigma_m: float, law: str = "physical") -> WindowInformation:
    """The information of a window of this command about both faults, at this damage."""
    command = np.ascontiguousarray(np.atleast_1d(np.asarray(command_m, dtype=float)))
    if command.ndim != 1 or command.size < 2 or not np.all(np.isfinite(command)):
        raise ValueError("the command must be a finite record of at least two samples")
    if not (jack_sigma_m > 0.0 and spool_sigma_m > 0.0):
        raise ValueError("the sensors' noise sigmas must be positive: they weigh the information")
    h = SENSITIVITY_STEP
    physics = on_sensitivity_grid(physics)
    points = ((clogging, gain_loss), (clogging + h, gain_loss), (clogging, gain_loss + h))
    gains = tuple(np.array(g, dtype=float) for g in zip(*(fault_laws(physics, c, g, law) for c, g in points)))
    state = model.initial_state(len(points), float(command[0]))
    jack, spool, _ = model.advance(state, physics, gains, np.repeat(command[None], len(points), axis=0), rate_hz)
    d_jack, d_spool = (jack[1:] - jack[0]) / h, (spool[1:] - spool[0]) / h
    fisher = d_jack @ d_jack.T / jack_sigma_m ** 2 + d_spool @ d_spool.T / spool_sigma_m ** 2
    return WindowInformation(fisher, int(command.size))


def gate(information: WindowInformation, gate_sigma_pct: float = GATE_SIGMA_PCT) -> dict:
    """Per fault, why the window withholds it ('' where it may be diagnosed)."""
    out = {}
    for fault, sigma in information.bound_sigma_pct.items():
        name = fault.replace("_", " ")
        out[fault] = "" if sigma <= gate_sigma_pct else (
            f"the window tells too little of {name}: its bound sigma {sigma:.3g} pp is above the gate "
            f"{gate_sigma_pct:g} pp" if math.isfinite(sigma) else f"the window tells nothing of {name}")
    return out
