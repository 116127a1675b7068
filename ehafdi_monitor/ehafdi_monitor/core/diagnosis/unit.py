"""What the monitor knows of one unit before a window: the tolerance prior of a unit it has not
commissioned, or the baseline it learned at commissioning, each with its covariance.

No two servo-actuators are built alike. The fit therefore works on the unit's own parameters:
its damage since commissioning (or since new, before it) and the lumped parameters a step window
can identify, each with what is known of it:

  clogging, gain_loss   the unit's own first-stage deviations at commissioning (K0, G0), as the
                        fault laws' fractions; the faults published are the changes since then
  feedback_wire         ln of the factor on the feedback-wire stiffness K_FB
  amplifier_gain        ln of the factor on the servo-amplifier gain GSA
  flow_gain             ln of the factor on the second-stage flow gain GQ2
  spool_lag_s           the spool transducer's group delay (its demodulator's low-pass), s
  jack_lag_s            the jack transducer's, s (the loop closes on that lagged reading)
  intra_sample          the share of the jack's motion within a sample that the loop sees:
                        1 an analog loop, 0 a digital one that holds its reading

Before commissioning the tolerance table is the prior (docs/diagnosis.md §8): the damage is counted from
the nominal design (K0 = G0 = 0 exactly), the factors spread as the table says, the transducer
lags and the loop type are unknown within broad priors. The monitor is never told a unit's
bandwidth, resolution or loop type; commissioning finds them, or their effect.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ehafdi_physics.model import SENSOR_DAMPING
from ehafdi_physics.parameters import EhaParameters, changed_parameters
from ehafdi_physics.tolerances import ToleranceTable

PARAMETERS = ("clogging", "gain_loss", "feedback_wire", "amplifier_gain", "flow_gain", "spool_lag_s", "jack_lag_s",
              "intra_sample")
INDEX = {name: k for k, name in enumerate(PARAMETERS)}
FACTORS = {"feedback_wire": "feedback_wire_factor", "amplifier_gain": "amplifier_gain_factor",
           "flow_gain": "flow_gain_factor"}
# An unknown transducer lag: 0 to about 0.45 ms (a low-pass of 500 Hz or more); a 1 kHz
# demodulator lags 0.225 ms.
LAG_PRIOR_S = 2.5e-4
INTRA_SAMPLE_PRIOR = (1.0, 0.5)      # analog most likely, digital possible


@dataclass(frozen=True)
class UnitModel:
    """The monitor's knowledge of one unit: a Gaussian over PARAMETERS."""

    serial: str
    mean: np.ndarray                     # (len(PARAMETERS),)
    covariance: np.ndarray               # (len(PARAMETERS), len(PARAMETERS))
    commissioned: bool = False
    since: str = ""                      # ISO 8601 UTC of the commissioning
    windows: int = 0                     # the windows it was learned from
    model_id: str = ""                   # the model file it was learned with
    jack_noise_m: float = float("nan")   # the unit's acquisition noise at commissioning
    spool_noise_m: float = float("nan")
    notes: dict = field(default_factory=dict, compare=False)
    reading_error_m: float = 0.0         # the jack record against the loop's own reading (0: the same)
    # The baseline as healthy operational windows refined it (the same parameters; None: not yet):
    # what operational diagnoses use, while step windows keep the step baseline they were learned on.
    operational_mean: np.ndarray | None = None
    operational_covariance: np.ndarray | None = None
    operational_windows: int = 0
    operational_passes: int = 0          # Gauss-Newton passes of that refinement, each on windows of its own

    def operational_view(self) -> "UnitModel":
        """The unit as operational windows are diagnosed against it: the refined baseline where
        operational windows refined it, else the step baseline."""
        if self.operational_mean is None:
            return self
        return dataclasses.replace(self, mean=self.operational_mean, covariance=self.operational_covariance,
                                   operational_mean=None, operational_covariance=None, operational_passes=0)

    def value(self, name: str) -> float:
        return float(self.mean[INDEX[name]])

    def sigma(self, name: str) -> float:
        return float(math.sqrt(max(self.covariance[INDEX[name], INDEX[name]], 0.0)))

    def physics(self, nominal: EhaParameters) -> EhaParameters:
        """The unit's parameter set: the nominal one with its mean factors, and the jack
        transducer's low-pass, through which the loop sees the jack move within a sample."""
        unit = changed_parameters(nominal, **{change: math.exp(self.value(name)) for name, change in FACTORS.items()})
        return dataclasses.replace(unit, jack_sensor_bandwidth_hz=bandwidth_hz(self.value("jack_lag_s")))

    def total_damage(self, clogging_since: float, gain_loss_since: float) -> tuple[float, float]:
        """The fault laws' fractions of damage since commissioning on top of the unit's own."""
        k0, g0 = self.value("clogging"), self.value("gain_loss")
        return 1.0 - (1.0 - k0) * (1.0 - clogging_since), 1.0 - (1.0 - g0) * (1.0 - gain_loss_since)

    def to_dict(self) -> dict:
        return {"serial": self.serial, "parameters": list(PARAMETERS), "mean": [float(v) for v in self.mean],
                "covariance": [[float(v) for v in row] for row in self.covariance],
                "commissioned": self.commissioned, "since": self.since, "windows": self.windows,
                "model_id": self.model_id, "jack_noise_m": _finite_or_none(self.jack_noise_m),
                "spool_noise_m": _finite_or_none(self.spool_noise_m), "reading_error_m": float(self.reading_error_m),
                "operational_mean": None if self.operational_mean is None else [float(v) for v in self.operational_mean],
                "operational_covariance": None if self.operational_covariance is None else
                [[float(v) for v in row] for row in self.operational_covariance],
                "operational_windows": int(self.operational_windows),
                "operational_passes": int(self.operational_passes), "notes": dict(self.notes)}

    @classmethod
    def from_dict(cls, d: dict) -> "UnitModel":
        names = tuple(d["parameters"])
        if names != PARAMETERS:
            raise ValueError(f"a baseline over {names}, not {PARAMETERS}")
        mean, covariance = _gaussian(d["mean"], d["covariance"])
        operational = (None, None) if d.get("operational_mean") is None else _gaussian(d["operational_mean"],
                                                                                       d["operational_covariance"])
        return cls(str(d["serial"]), mean, covariance, bool(d["commissioned"]), str(d.get("since", "")),
                   int(d.get("windows", 0)), str(d.get("model_id", "")),
                   _nan_if_none(d.get("jack_noise_m")), _nan_if_none(d.get("spool_noise_m")), dict(d.get("notes", {})),
                   reading_error_m=_reading_error(d.get("reading_error_m", 0.0)),
                   operational_mean=operational[0], operational_covariance=operational[1],
                   operational_windows=int(d.get("operational_windows", 0)),
                   operational_passes=int(d.get("operational_passes", 0)))


def _gaussian(mean, covariance) -> tuple[np.ndarray, np.ndarray]:
    mean, covariance = np.asarray(mean, dtype=float), np.asarray(covariance, dtype=float)
    if mean.shape != (len(PARAMETERS),) or covariance.shape != (len(PARAMETERS),) * 2 or not (
            np.all(np.isfinite(mean)) and np.all(np.isfinite(covariance))):
        raise ValueError("a baseline's mean and covariance must be finite, of the parameters' size")
    return mean, covariance


def bandwidth_hz(lag_s: float) -> float:
    """The bandwidth of a Butterworth transducer low-pass of that group delay (2 zeta / omega);
    0 (none) for a lag of a tenth of a microsecond or less."""
    return 0.0 if lag_s <= 1e-7 else 2.0 * SENSOR_DAMPING / (2.0 * math.pi * lag_s)


def _reading_error(v) -> float:
    value = float(v)
    if not (math.isfinite(value) and 0.0 <= value < 1e-3):
        raise ValueError(f"a baseline's reading error must be within 0-1 mm, got {v!r}")
    return value


def _finite_or_none(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _nan_if_none(v):
    return float("nan") if v is None else float(v)


def prior_unit(tolerances: ToleranceTable, serial: str = "") -> UnitModel:
    """A unit the monitor has not commissioned: the tolerance table's spreads as its prior."""
    mean = np.zeros(len(PARAMETERS))
    sigma = np.zeros(len(PARAMETERS))
    for name, change in FACTORS.items():
        sigma[INDEX[name]] = tolerances.log_sigma(change)
    sigma[INDEX["spool_lag_s"]] = sigma[INDEX["jack_lag_s"]] = LAG_PRIOR_S
    mean[INDEX["intra_sample"]], sigma[INDEX["intra_sample"]] = INTRA_SAMPLE_PRIOR
    return UnitModel(serial, mean, np.diag(sigma ** 2))
