"""Node processes killed (SIGKILL) and restarted, and stopped (SIGSTOP) past the stale timeout:
the health goes STALE within its timeout and says so in `health` (current false), late
windows are never reported current, every process recovers after a restart, and the monitor's
SQLite history survives kill -9 with at most the diagnosis being written lost."""
import signal
import sqlite3
import time

from diagnostic_msgs.msg import DiagnosticStatus

from helpers.processes import NodeProcess, Observer, stop_all

HEALTH = "eha: EHA health"
SENSOR_INPUT = "eha/feature_node: sensor input"
STALE_S = 1.0
# STALE is decided on the 1 s diagnostics timer: at most the timeout, one period and DDS latency
STALE_WITHIN_S = STALE_S + 1.0 + 1.0
OK, STALE = DiagnosticStatus.OK, DiagnosticStatus.STALE


def node_set(tmp_path, factor=1.0):
    """The three nodes at real time: their stamps then follow the wall clock, which the monitor's
    age of a window is measured against (faster, windows would come from its future). The unit is
    not commissioned: a baseline completed by a restart would start the trend anew, and the
    trend resumed from the store is what is checked here."""
    return [NodeProcess("simulator_node", f"real_time_factor:={factor}", "step_test_period_s:=0.3"),
            NodeProcess("feature_node", f"input_timeout_s:={STALE_S}"),
            NodeProcess("monitor_node", f"stale_timeout_s:={STALE_S}", f"history_dir:={tmp_path}",
                        "auto_commission:=false")]


def current_health(observer, after):
    return [m for m in observer.health_after(after) if m.current]


# A restarted process loads rclpy, numba's kernels and the model as a first start does, and on a
# CI machine after a thousand tests that once took over 30 s: a restart gets a first start's time.
START_WITHIN_S = 60.0


def wait_current(observer, processes, timeout_s=START_WITHIN_S):
    """Until a current health arrives and the status is OK; the time it took."""
    start = time.monotonic()
    ok = observer.spin_until(lambda: current_health(observer, start) and observer.level(HEALTH, start) == OK,
                             timeout_s)
    assert ok, (observer.values(HEALTH), observer.values(SENSOR_INPUT),
                {p.name: (p.alive(), p.stderr_tail(1500)) for p in processes})
    return time.monotonic() - start


def store_times(path) -> list:
    """The window times of the stored diagnoses, oldest first; the store must be intact."""
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        assert db.execute("PRAGMA quick_check").fetchone()[0] == "ok"
        return [t for (t,) in db.execute("SELECT sim_time_s FROM diagnosis ORDER BY id")]
    finally:
        db.close()


def since_time_went_back(times) -> int:
    """How many of the last stored diagnoses follow on in time (stamps that go back, as from a
    restarted simulator that ran faster than real time, start a new trend)."""
    n = 1
    while n < len(times) and times[-n - 1] <= times[-n]:
        n += 1
    return n


def test_kill_9_of_each_node_gives_stale_and_a_restart_recovers(ros_context, tmp_path):
    simulator, feature, monitor = processes = node_set(tmp_path)
    observer = Observer(ros_context, name="kill_observer")
    timings = {}
    try:
        timings["start"] = wait_current(observer, processes)

        # the feature node dies: no more windows, the health goes stale and says so
        feature.kill9()
        killed = time.monotonic()
        timings["feature STALE"] = observer.wait_level(HEALTH, STALE, STALE_WITHIN_S + 2, after=killed)
        assert timings["feature STALE"] is not None and timings["feature STALE"] <= STALE_WITHIN_S, timings
        assert observer.spin_until(lambda: any(not m.current for m in observer.health_after(killed)), 3), \
            "the latched health was not republished as not current"
        feature.start()
        timings["feature restart"] = wait_current(observer, processes)

        # the simulator dies: both statuses go stale; a subscriber that joins now is told the
        # latched health is not current
        simulator.kill9()
        killed = time.monotonic()
        timings["simulator STALE"] = observer.wait_level(HEALTH, STALE, STALE_WITHIN_S + 2, after=killed)
        assert timings["simulator STALE"] is not None and timings["simulator STALE"] <= STALE_WITHIN_S, timings
        assert observer.wait_level(SENSOR_INPUT, STALE, STALE_WITHIN_S + 2, after=killed) is not None
        late = Observer(ros_context, name="late_joiner")
        try:
            assert late.spin_until(lambda: late.health, 5), "no latched health for a late subscriber"
            assert not late.health[-1][1].current
        finally:
            late.close()
        simulator.start()
        timings["simulator restart"] = wait_current(observer, processes)

        # the monitor dies: every diagnosis it published is in its store, which is intact
        store = tmp_path / "eha.sqlite"
        monitor.kill9()
        published = {(m.window_start.sec, m.window_start.nanosec) for m in current_health(observer, 0)}
        times = store_times(store)
        rows = len(times)
        assert rows >= len(published), (rows, len(published))
        monitor.start()
        timings["monitor restart"] = wait_current(observer, processes)
        observer.wait(1.5)     # statuses the killed monitor left queued are older than this one
        prognosis = observer.values("eha: EHA prognosis", time.monotonic() - 1.0)
        assert int(prognosis["diagnoses_resumed"]) == since_time_went_back(times), (prognosis, times)
        after = store_times(store)
        assert after[:rows] == times and len(after) > rows, "the restarted monitor lost or does not append history"
        assert all(p.alive() for p in processes), [p.stderr_tail(600) for p in processes]
        print("kill -9 and restart:", {k: round(v, 2) for k, v in timings.items()}, f"store rows {rows}")
    finally:
        observer.close()
        codes = stop_all(processes)
    assert codes == [0, 0, 0], [p.stderr_tail(600) for p in processes]


def stop_for(process, seconds, observer):
    process.signal(signal.SIGSTOP)
    stopped = time.monotonic()
    try:
        observer.wait(seconds)
    finally:
        process.signal(signal.SIGCONT)
    return stopped, time.monotonic()


def check_late_windows(observer, resumed):
    """After a resume: no window older than the stale timeout is current, the status is not OK
    before the first current window, and it is OK again after it. The late windows."""
    assert observer.spin_until(lambda: current_health(observer, resumed), 15), observer.values(HEALTH)
    after = observer.health_after(resumed)
    late = [m for m in after if m.window_age_s > STALE_S]
    assert not any(m.current for m in late), "a window older than the stale timeout was reported current"
    assert all(m.window_age_s <= STALE_S for m in after if m.current)
    first_current = next(t for t, m in observer.health if t > resumed and m.current)
    levels = [s.level for t, s in observer.statuses[HEALTH] if resumed < t < first_current]
    assert OK not in levels, levels
    assert observer.wait_level(HEALTH, OK, 5, after=first_current) is not None
    return late


def test_a_stopped_node_gives_stale_and_late_windows_are_never_current(ros_context, tmp_path):
    processes = node_set(tmp_path)
    feature, monitor = processes[1], processes[2]
    observer = Observer(ros_context, name="stop_observer")
    try:
        wait_current(observer, processes, 60)
        # the feature node stopped for 3 s: STALE within the timeout, and only then
        stopped, resumed = stop_for(feature, 3.0, observer)
        went_stale = next((t - stopped for t, s in observer.statuses[HEALTH] if t > stopped and s.level == STALE), None)
        assert went_stale is not None and went_stale <= STALE_WITHIN_S, went_stale
        levels = [s.level for t, s in observer.statuses[HEALTH] if stopped + went_stale <= t <= resumed]
        assert set(levels) == {STALE}, levels
        late_feature = check_late_windows(observer, resumed)
        # the monitor stopped for 3 s: the features queue hands it ten windows that are now late
        _, resumed = stop_for(monitor, 3.0, observer)
        late = check_late_windows(observer, resumed)
        assert len(late) >= 5, [(m.window_index, round(m.window_age_s, 2)) for m in observer.health_after(resumed)]
        print(f"SIGSTOP 3 s: feature node: STALE after {went_stale:.2f} s, {len(late_feature)} late windows "
              f"after it; monitor: {len(late)} late windows, {min(m.window_age_s for m in late):.2f}-"
              f"{max(m.window_age_s for m in late):.2f} s old, none current")
    finally:
        observer.close()
        codes = stop_all(processes)
    assert codes == [0, 0, 0], [p.stderr_tail(600) for p in processes]
