"""In-flight diagnosis through ROS: operational windows cut by the feature node from ordinary
commands, diagnosed by the monitor against the unit's baseline and published on health with their
kind; a fault a window cannot tell withheld with its reason; a held position no diagnosis at all;
the baseline refined by the first healthy operational windows after commissioning."""
import numpy as np
import pytest

from helpers.features import FeatureHarness
from helpers.models import usable_model_path
from helpers.monitor import Harness, features_message, operational_message
from helpers.ros import spin_until, status_values
from helpers.streams import sample_blocks

WINDOWS = 5                      # commissioning windows of these tests (the default is 20)
UNIT_SEED = 91
PAPER_NOISE = dict(noise_jack_sigma_m=10e-6, noise_spool_sigma_m=1e-6)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    return usable_model_path(tmp_path_factory.mktemp("model"))


def unit_changes():
    from ehafdi_physics.tolerances import ToleranceTable
    return ToleranceTable.load().draw(UNIT_SEED)


def flown(preset, seconds, seed, clogging_pct=0.0, gain_loss_pct=0.0):
    """Operational windows (1 s) of the unit flying a preset, or holding its position (None)."""
    from ehafdi_monitor.core.windows.operational import operational_windows
    from ehafdi_sim.core.simulator import ActuatorStream, SimulatorConfig

    values = dict(clogging_pct=clogging_pct, gain_loss_pct=gain_loss_pct, seed=seed, step_test_period_s=0.0,
                  **PAPER_NOISE, **unit_changes())
    if preset:
        values.update(command_profile="random", command_band_hz={"active": [0.2, 10.0], "gentle": [0.2, 3.0]}[preset],
                      command_rms_mm=2.0)
    config = SimulatorConfig.from_values(values)
    b = ActuatorStream(config).next_block(int(seconds * 10_000) + 1)
    return operational_windows(np.arange(b.command_m.size) / 1e4, b.command_m, b.jack_m, b.spool_m)[1:]


def step_windows(n):
    from ehafdi_monitor.core.windows.windowing import features_of_window
    from ehafdi_tools.offline import simulated_windows

    changes = unit_changes()
    out = simulated_windows(np.zeros(n), np.zeros(n), seed=np.arange(n) + 7000,
                            changes={k: np.full(n, v) for k, v in changes.items()}, noise_jack_m=10e-6,
                            noise_spool_m=1e-6)
    return [(features_of_window(w), w) for _, w in out]


def send_and_wait(h, msg, index):
    h.send(msg)
    assert spin_until(h.executor, lambda: h.health and h.health[-1].window_index == index)
    return h.health[-1]


def test_operational_windows_are_diagnosed_against_the_unit_and_refine_its_baseline(ros_context, model_path, tmp_path):
    from ehafdi_msgs.msg import FaultHealth, Health, StepFeatures

    h = Harness(ros_context, model_path, history_dir=str(tmp_path), unit_serial="SN-91", commission_windows=WINDOWS)
    try:
        index = 0
        for item in step_windows(WINDOWS):                      # commissioned on step tests
            send_and_wait(h, features_message(item, index), index)
            index += 1
        healthy = []
        for window in flown("active", 6.0, 101):                # its first minutes of operation
            healthy.append(send_and_wait(h, operational_message(window, index), index))
            index += 1
        assert all(m.window_kind == StepFeatures.WINDOW_OPERATIONAL and m.commissioned for m in healthy)
        assert all(m.verdict == Health.VERDICT_DIAGNOSED and m.gain_loss.level == 0 for m in healthy)
        unit = status_values(_status(h))["unit"]
        assert f"refined by {WINDOWS} operational windows" in unit, unit

        faulted = [send_and_wait(h, operational_message(w, index + k), index + k)
                   for k, w in enumerate(flown("active", 3.0, 102, 0.0, 8.0))]
        index += len(faulted)
        for m in faulted:
            g = m.gain_loss
            assert m.verdict == Health.VERDICT_DIAGNOSED and g.level == 1 and g.withheld_reason == ""
            assert abs(g.magnitude_pct - 8.0) < 4 * g.sigma_pct and g.bound_sigma_pct <= 0.25

        gentle = [send_and_wait(h, operational_message(w, index + k), index + k)
                  for k, w in enumerate(flown("gentle", 3.0, 103, 0.0, 8.0)[:1])]
        index += len(gentle)
        for m in gentle:      # gain loss told, clogging withheld with its reason and bound
            assert m.gain_loss.level == 1 and m.gain_loss.withheld_reason == ""
            if m.clogging.withheld_reason:
                assert m.clogging.level == FaultHealth.LEVEL_UNKNOWN and np.isnan(m.clogging.magnitude_pct)
                assert m.clogging.bound_sigma_pct > 0.25 and "too little" in m.clogging.withheld_reason

        before = len(h.health)
        for k, window in enumerate(flown(None, 3.0, 104, 0.0, 8.0)):      # a held position
            h.send(operational_message(window, index + k))
        assert spin_until(h.executor, lambda: int(status_values(_status(h))["windows_withheld"]) == 2)
        assert len(h.health) == before              # no diagnosis at all: the last health stands
        assert "tells nothing" in status_values(_status(h))["last_withheld_reason"]
    finally:
        h.close()


def _status(h):
    h.diagnostics.clear()
    assert spin_until(h.executor, lambda: h.last_status() is not None, timeout_s=5.0)
    return h.last_status()


def test_the_feature_node_cuts_operational_windows_of_ordinary_commands(ros_context, model_path):
    from ehafdi_msgs.msg import StepFeatures

    window = flown("gentle", 2.0, 105)[0]
    h = FeatureHarness(ros_context, model_file=model_path, operational_window_s=0.5, operational_overlap=0.5)
    try:
        n = window.command_m.size
        h.send(sample_blocks(window.command_m, window.jack_m, window.spool_m))
        got = h.wait_for_features(3)        # 1 s: windows from 0, 0.25 and 0.5 s
        assert all(m.window_kind == StepFeatures.WINDOW_OPERATIONAL and m.valid for m in got)
        np.testing.assert_array_equal(got[1].command_m, window.command_m[2500:7501])
        np.testing.assert_array_equal(got[2].spool_m, window.spool_m[5000:10001])
        assert [m.window_index for m in got] == [0, 1, 2] and np.isnan(got[0].delay_time_s) and n == 10_001
    finally:
        h.close()
