"""What flying a command preset sets on the node set: the simulator's command profile, and the
feature node's operational windows. The launch files and ehafdi-stack --demo both use it."""

from __future__ import annotations

from ehafdi_monitor.core.windows.operational import OPERATIONAL_WINDOW_S
from ehafdi_sim.core.command_profiles import COMMAND_PRESETS

FLIGHT_PROFILES = ("steps", *COMMAND_PRESETS)    # steps: step tests only, as on the ground


def flight_parameters(profile: str, step_tests: bool = True) -> dict:
    """{node name: {parameter: value}} for a command profile: 'steps' (none flown), or a preset of
    ordinary operation (gentle, active) with the feature node cutting operational windows;
    step_tests False stops the step tests (in flight no aircraft injects them)."""
    if profile not in FLIGHT_PROFILES:
        raise ValueError(f"command profile {profile!r}: one of {', '.join(FLIGHT_PROFILES)}")
    if profile == "steps":
        return {"simulator_node": {"command_profile": "steps"}, "feature_node": {}}
    band_hz, rms_mm = COMMAND_PRESETS[profile]
    simulator = {"command_profile": "random", "command_band_hz": [float(f) for f in band_hz],
                 "command_rms_mm": float(rms_mm)}
    if not step_tests:
        simulator["step_test_period_s"] = 0.0
    return {"simulator_node": simulator, "feature_node": {"operational_window_s": OPERATIONAL_WINDOW_S}}
