"""The flight-control computer's command beyond step tests: band-limited random, doublets and
sweeps about the trim position, sample by sample and seeded.

A profile is a function of the absolute sample index, so a run gives the same command whatever
its block lengths. `random` is white Gaussian noise through a Butterworth band-pass (scipy's
second-order sections, their state carried from block to block), scaled to its RMS; `doublets`
are +A then -A (A the RMS setting: the doublet's RMS while it lasts), each half 1/(2 f_high),
one every 1/f_low; `sweep` is a logarithmic chirp from
f_low to f_high and back down over about 20/f_low, of amplitude sqrt(2) times the RMS. The command
presets of docs/user_guide.md (`gentle`, `active`) are values of the band and the RMS.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from ehafdi_physics.parameters import ParameterError

COMMAND_PROFILES = ("steps", "random", "doublets", "sweep")
# what a pilot's or autopilot's small corrections look like, and what gust-load and
# structural-mode control laws add: (band low, band high) Hz and RMS mm
COMMAND_PRESETS = {"gentle": ((0.2, 3.0), 2.0), "active": ((0.2, 10.0), 2.0)}
BAND_ORDER = 4              # of each edge of the Butterworth band-pass
SETTLE_PERIODS = 10         # the random profile's filter is run this many 1/f_low before its first sample
SWEEP_PERIODS = 20          # a sweep's up and down take this many 1/f_low


def check_band(band_hz, rate_hz: float) -> tuple[float, float]:
    """(f_low, f_high), 0 < f_low < f_high below the Nyquist frequency, or a ParameterError."""
    try:
        low, high = (float(f) for f in band_hz)
    except (TypeError, ValueError):
        raise ParameterError(f"command_band_hz must be two frequencies [low, high], got {band_hz!r}") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high < 0.5 * rate_hz):
        raise ParameterError(f"command_band_hz must be 0 < low < high < {0.5 * rate_hz:g} Hz (half the sensor "
                             f"rate), got [{low:g}, {high:g}]")
    return low, high


class CommandProfile:
    """The operational command of one profile, in metres about the trim, for absolute samples."""

    def __init__(self, profile: str, band_hz, rms_m: float, rate_hz: float, seed: int, start_index: int = 0):
        if profile not in COMMAND_PROFILES:
            raise ParameterError(f"command_profile must be one of {', '.join(COMMAND_PROFILES)}, got {profile!r}")
        if not (math.isfinite(rms_m) and rms_m >= 0.0):
            raise ParameterError(f"the command RMS must be >= 0, got {rms_m!r}")
        self.profile, self.rms_m, self.rate_hz = profile, float(rms_m), float(rate_hz)
        self.low_hz, self.high_hz = check_band(band_hz, rate_hz)
        self.next_index = int(start_index)      # a profile set mid-run starts there, drawn from a stream of its own
        if profile == "random":
            self._sos = signal.butter(BAND_ORDER, (self.low_hz, self.high_hz), btype="bandpass", fs=rate_hz,
                                      output="sos")
            self._rng = np.random.default_rng([int(seed), 0x636D64, self.next_index])      # "cmd"
            # the filter's gain on white noise, from its impulse response, sets the input's sigma
            impulse = np.zeros(int(SETTLE_PERIODS * 4 * rate_hz / self.low_hz))
            impulse[0] = 1.0
            self._input_sigma = self.rms_m / math.sqrt(float(np.sum(signal.sosfilt(self._sos, impulse) ** 2)))
            self._zi = np.zeros((self._sos.shape[0], 2))
            self._filtered(int(SETTLE_PERIODS * rate_hz / self.low_hz))   # stationary from sample 0

    def _filtered(self, n: int) -> np.ndarray:
        out, self._zi = signal.sosfilt(self._sos, self._input_sigma * self._rng.standard_normal(n), zi=self._zi)
        return out

    def commands(self, first_index: int, n: int) -> np.ndarray:
        """The command of samples first_index .. first_index + n - 1 (m). The random profile is a
        stream: samples are drawn in order, and a block that starts later skips those before it."""
        if self.profile == "steps" or self.rms_m == 0.0:
            return np.zeros(n)
        t = (first_index + np.arange(n)) / self.rate_hz
        if self.profile == "random":
            if first_index < self.next_index:
                raise ValueError(f"the random command is a stream: sample {first_index} is before {self.next_index}")
            if first_index > self.next_index:
                self._filtered(first_index - self.next_index)
            self.next_index = first_index + n
            return self._filtered(n)
        if self.profile == "doublets":
            phase = np.mod(t, 1.0 / self.low_hz)
            half = 0.5 / self.high_hz
            return self.rms_m * (np.where(phase < half, 1.0, 0.0) - np.where((phase >= half) & (phase < 2 * half),
                                                                              1.0, 0.0))
        # sweep: log chirp up over half the period, then down, amplitude sqrt(2)*RMS; the half
        # period is rounded so that a whole sweep holds whole cycles (no jump where it repeats)
        ratio = self.high_hz / self.low_hz
        per_half = 2.0 * self.low_hz * (ratio - 1.0) / math.log(ratio)      # cycles of a sweep per second of half
        half = max(1, round(per_half * 0.5 * SWEEP_PERIODS / self.low_hz)) / per_half
        period = 2.0 * half
        k = math.log(ratio) / half
        tau = np.mod(t, period)
        rising = tau < half
        s = np.where(rising, tau, tau - half)
        up = (np.exp(k * s) - 1.0) / k                   # integral of f_low*e^(k s) / f_low
        down = (math.exp(k * half) - np.exp(k * (half - s))) / k
        cycles = self.low_hz * np.where(rising, up, (math.exp(k * half) - 1.0) / k + down)
        return math.sqrt(2.0) * self.rms_m * np.sin(2.0 * math.pi * cycles)
