"""core.history: round trip, WAL, kill -9 survival, retention, typed failures, resume; schema
version 2: rows by unit, baselines superseded in one transaction, events, the upgrade of a
version-1 file."""
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from ehafdi_monitor.core.prognosis.history import (
    COLUMNS,
    EVENT_KINDS,
    SCHEMA_VERSION,
    BaselineRecord,
    FaultRecord,
    HistoryError,
    HistoryRow,
    HistoryStore,
    Retention,
    current_segment,
    default_history_dir,
    history_path,
    resume,
    store_name,
)
from ehafdi_monitor.core.prognosis.trend import Prognoser


def row(i, clogging=1.0, gain_loss=0.5, sim_h=None, outcomes=("accepted", "accepted"), starts=(0.0, 0.0),
        wall=None, unit=""):
    sim_s = (i if sim_h is None else sim_h) * 3600.0
    return HistoryRow(wall_time_s=time.time() if wall is None else wall, sim_time_s=sim_s, window_index=i,
                      model_id="m1", verdict="diagnosed", unit_serial=unit,
                      faults={"clogging": FaultRecord(clogging, 0.15, 0, "diagnosed", outcomes[0], starts[0]),
                              "gain_loss": FaultRecord(gain_loss, 0.005, 0, "diagnosed", outcomes[1], starts[1])})


def test_round_trip_wal_and_schema_version(tmp_path):
    with HistoryStore.for_actuator("/left_aileron", tmp_path) as store:
        first = store.append(row(0))
        store.append(HistoryRow(1.0, 7200.0, 1, "m1", "invalid",
                                {"clogging": FaultRecord(math.nan, math.nan, -1, "invalid")}))
        assert store.count() == 2 and first == 1
    path = tmp_path / "left_aileron.sqlite"
    assert path == history_path("/left_aileron", tmp_path)
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert [c[1] for c in db.execute("PRAGMA table_info(diagnosis)")] == list(COLUMNS)
    assert COLUMNS.index("unit_serial") == COLUMNS.index("verdict") + 1
    tables = {name for (name,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    indexes = {name for (name,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    db.close()
    assert {"diagnosis", "baseline", "event", "meta"} <= tables
    assert {"diagnosis_unit", "baseline_current", "event_unit"} <= indexes
    with HistoryStore(path, readonly=True) as store:
        a, b = store.rows()
    assert a.faults["clogging"].magnitude_pct == 1.0 and a.faults["gain_loss"].sigma_pct == 0.005
    assert a.t_h == 0.0 and a.model_id == "m1" and a.id == 1
    assert b.verdict == "invalid" and math.isnan(b.faults["clogging"].magnitude_pct)
    assert "gain_loss" not in b.faults


def test_default_folder_follows_ros_home(tmp_path):
    assert default_history_dir({"ROS_HOME": str(tmp_path)}) == tmp_path / "ehafdi"
    assert default_history_dir({}) == default_history_dir({"HOME": "x"}).parent.parent / ".ros" / "ehafdi"
    assert store_name("/a/b") == "a.b.sqlite" and store_name("") == "actuator.sqlite"


CHILD = textwrap.dedent("""
    import sys, time
    from ehafdi_monitor.core.prognosis.history import HistoryStore, HistoryRow, FaultRecord
    store = HistoryStore(sys.argv[1])
    i = 0
    while True:
        store.append(HistoryRow(time.time(), i * 10.0, i, "m", "diagnosed",
                                {"clogging": FaultRecord(float(i), 0.1, 0)}))
        print(i + 1, flush=True)       # rows committed so far
        i += 1
""")


def test_kill_9_loses_at_most_the_last_diagnosis(tmp_path):
    path = tmp_path / "eha.sqlite"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        committed = 0
        deadline = time.monotonic() + 20.0
        while committed < 40 and time.monotonic() < deadline:
            committed = int(child.stdout.readline())
        os.kill(child.pid, signal.SIGKILL)
        child.wait(5.0)
        # the child may have committed a row or two after the last line we read
        for line in child.stdout:
            committed = int(line)
    finally:
        if child.poll() is None:
            child.kill()
    assert committed >= 40
    with HistoryStore(path) as store:            # reopens (integrity check passes)
        rows = store.rows()
        assert committed <= len(rows) <= committed + 1
        assert [r.window_index for r in rows] == list(range(len(rows)))
        store.append(row(10_000))                # and takes new rows


def test_retention_bounds_the_rows_and_the_age(tmp_path):
    with HistoryStore(tmp_path / "a.sqlite", Retention(max_rows=50, prune_every=10)) as store:
        for i in range(205):
            store.append(row(i))
        assert 50 <= store.count() <= 60
        assert store.rows()[-1].window_index == 204
        assert store.prune() > 0 and store.count() == 50
        assert [r.window_index for r in store.rows()] == list(range(155, 205))
    with HistoryStore(tmp_path / "b.sqlite", Retention(max_age_s=3600.0)) as store:
        now = time.time()
        for i in range(10):
            store.append(row(i, wall=now - 7200.0 + i * 600.0))     # i < 6 older than an hour
        assert store.prune(now_wall_s=now) == 6 and store.count() == 4


def test_the_kept_row_count_follows_appends_prunes_and_reopening(tmp_path):
    """stored() keeps the count a monitor publishes with every window without scanning the
    table each time; it must agree with the file through appends, the retention's prunes and a
    reopening."""
    path = tmp_path / "a.sqlite"
    with HistoryStore(path, Retention(max_rows=30, prune_every=7)) as store:
        for i in range(100):
            store.append(row(i))
            assert store.stored() == store.count(), i
        assert store.prune() > 0 and store.stored() == store.count() == 30
    with HistoryStore(path) as store:
        assert store.stored() == 30
        store.append(row(100))
        assert store.stored() == store.count() == 31


def test_corrupt_store_raises_the_typed_error(tmp_path):
    path = tmp_path / "eha.sqlite"
    path.write_bytes(b"this is not a database" * 100)
    with pytest.raises(HistoryError) as info:
        HistoryStore(path)
    assert info.value.reason == "corrupt" and str(path) in str(info.value)
    # a damaged page inside a real store
    good = tmp_path / "good.sqlite"
    with HistoryStore(good) as store:
        for i in range(300):
            store.append(row(i))
    data = bytearray(good.read_bytes())
    for offset in range(4096 * 2, len(data), 4096):
        data[offset:offset + 64] = b"\xff" * 64
    good.write_bytes(bytes(data))
    (tmp_path / "good.sqlite-wal").unlink(missing_ok=True)
    with pytest.raises(HistoryError) as info:
        HistoryStore(good).rows()
    assert info.value.reason == "corrupt"


def test_locked_store_fails_append_then_recovers(tmp_path):
    path = tmp_path / "eha.sqlite"
    store = HistoryStore(path, busy_timeout_s=0.05)
    store.append(row(0))
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    with pytest.raises(HistoryError) as info:
        store.append(row(1))
    assert info.value.reason == "locked" and store.last_error is info.value
    prognoser = Prognoser()                      # the caller goes on from memory
    prognoser.update(1.0, {"clogging": (1.0, 0.15)})
    other.execute("ROLLBACK")
    other.close()
    store.append(row(2))
    assert store.last_error is None and store.count() == 2
    store.close()
    with pytest.raises(HistoryError) as info:
        store.append(row(3))
    assert info.value.reason == "closed"


def test_unwritable_stores_raise_the_typed_error(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("x")
    with pytest.raises(HistoryError) as info:
        HistoryStore.for_actuator("eha", blocker / "ehafdi")
    assert info.value.reason == "unwritable"
    with pytest.raises(HistoryError) as info:
        HistoryStore(tmp_path)                   # a folder, not a file
    assert info.value.reason == "unwritable"
    path = tmp_path / "eha.sqlite"
    HistoryStore(path).close()
    readonly = HistoryStore(path, readonly=True)
    with pytest.raises(HistoryError) as info:
        readonly.append(row(0))
    assert info.value.reason == "unwritable"
    readonly.close()
    if os.geteuid() != 0:                        # root ignores file modes
        path.chmod(0o444)
        with pytest.raises(HistoryError):
            HistoryStore(path).append(row(0))


def test_newer_schema_is_refused(tmp_path):
    path = tmp_path / "eha.sqlite"
    HistoryStore(path).close()
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.close()
    with pytest.raises(HistoryError) as info:
        HistoryStore(path)
    assert info.value.reason == "schema"


def _feed(prognoser, store, t_h, clogging):
    outcomes = prognoser.update(t_h, {"clogging": (clogging, 0.15), "gain_loss": (0.5, 0.005)})
    store.append(HistoryRow(time.time(), t_h * 3600.0, 0, "m1", "diagnosed", {
        f: FaultRecord(v, s, 0, "diagnosed", outcomes[f], prognoser[f].segment_start_h)
        for f, (v, s) in (("clogging", (clogging, 0.15)), ("gain_loss", (0.5, 0.005)))}))


def test_restart_resumes_the_prognosis_from_the_current_segment(tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 500.0, 5.0)
    truth = np.where(t < 250.0, 1.0 + 0.04 * t, 0.5 + 0.03 * (t - 250.0))    # maintenance at 250 h
    prognoser = Prognoser()
    with HistoryStore.for_actuator("eha", tmp_path) as store:
        for ti, yi in zip(t, truth + rng.normal(0, 0.15, t.size)):
            _feed(prognoser, store, ti, yi)
    before = prognoser.prognosis()
    assert before["clogging"].segment == 1
    with HistoryStore.for_actuator("eha", tmp_path) as store:   # the restarted monitor
        rows = store.rows(limit=4 * prognoser.config.window)
    restarted = Prognoser()
    replayed = resume(restarted, rows)
    after = restarted.prognosis()
    assert replayed["clogging"] == np.count_nonzero(t >= 250.0) and replayed["gain_loss"] == t.size
    assert after["clogging"].end_of_life == before["clogging"].end_of_life
    assert after["clogging"].damage_pct == pytest.approx(before["clogging"].damage_pct)
    assert after["clogging"].segment_start_h == 250.0


def test_current_segment_stops_at_a_restarted_clock():
    rows = [row(i, sim_h=h, starts=(0.0, 0.0)) for i, h in enumerate([5.0, 6.0, 7.0])]
    rows += [row(3 + i, sim_h=h, starts=(1.0, 1.0)) for i, h in enumerate([1.0, 2.0])]
    assert [r.t_h for r in current_segment(rows, "clogging")] == [1.0, 2.0]
    assert current_segment([], "clogging") == []


# -- schema version 2: units, baselines, events ------------------------------------------------

UNIT_DOCUMENT = {"serial": "SN1", "parameters": ["clogging", "gain_loss"], "mean": [0.01, -0.002],
                 "covariance": [[1e-4, 0.0], [0.0, 4e-6]], "commissioned": True, "since": "2025-01-01T00:00:00Z",
                 "windows": 20, "model_id": "m1", "jack_noise_m": None, "notes": {"by": "test"}}


def test_rows_carry_their_unit_and_are_read_by_unit(tmp_path):
    with HistoryStore(tmp_path / "a.sqlite") as store:
        units = ["SN1", "SN2", "", "SN1", "SN2", "SN1", "SN1"]
        ids = [store.append(row(i, unit=u)) for i, u in enumerate(units)]
        assert [r.unit_serial for r in store.rows()] == units
        sn1 = store.rows(unit_serial="SN1")
        assert [r.window_index for r in sn1] == [0, 3, 5, 6] and {r.unit_serial for r in sn1} == {"SN1"}
        # the limit is of that unit's rows: its last two, not the file's last two filtered
        assert [r.window_index for r in store.rows(limit=2, unit_serial="SN1")] == [5, 6]
        assert [r.window_index for r in store.rows(limit=3, unit_serial="SN2")] == [1, 4]
        assert [r.window_index for r in store.rows(unit_serial="")] == [2]
        assert store.rows(unit_serial="SN9") == []
        assert [r.window_index for r in store.rows(unit_serial="SN1", after_id=ids[3])] == [5, 6]
        assert [r.window_index for r in store.rows(limit=1, unit_serial="SN1", after_id=ids[3])] == [6]
        raw = store.raw_rows("SN2")
        assert [dict(zip(COLUMNS, v))["unit_serial"] for v in raw] == ["SN2", "SN2"]
        assert store.count() == 7                 # the file's rows, every unit's
        assert store.knows_unit("SN1") and store.knows_unit("") and not store.knows_unit("SN9")


def test_a_new_baseline_supersedes_the_current_one_and_keeps_it(tmp_path):
    path = tmp_path / "a.sqlite"
    with HistoryStore(path) as store:
        assert store.baseline("SN1") is None and store.baselines() == []
        store.append(row(0, unit="SN1"))
        first = store.save_baseline("SN1", UNIT_DOCUMENT, 3600.0, 20, "m1", wall_time_s=1000.0)
        assert isinstance(first, BaselineRecord) and first.current and first.after_row_id == 1
        assert first.document == UNIT_DOCUMENT and first.sim_time_s == 3600.0 and first.windows == 20
        other = store.save_baseline("SN2", {"serial": "SN2"}, math.nan, 5, "m1", wall_time_s=1500.0)
        store.append(row(1, unit="SN1"))
        store.append(row(2, unit="SN2"))
        second = store.save_baseline("SN1", dict(UNIT_DOCUMENT, windows=30), 7200.0, 30, "m2", wall_time_s=2000.0)
        assert second.after_row_id == 3 and second.id > first.id
        assert store.baseline("SN1") == second and store.baseline("SN2") == other
        assert math.isnan(other.sim_time_s) and math.isnan(store.baseline("SN2").sim_time_s)
    with HistoryStore(path, readonly=True) as store:      # all of it on disk
        old, new = store.baselines("SN1")
        assert (old.id, new.id) == (first.id, second.id)
        assert not old.current and old.superseded_wall_time_s == 2000.0 and old.document == UNIT_DOCUMENT
        assert new.current and new.document["windows"] == 30 and new.model_id == "m2"
        assert [b.unit_serial for b in store.baselines()] == ["SN1", "SN2", "SN1"]
        assert store.baseline("SN1") == new
    db = sqlite3.connect(path)
    current = dict(db.execute("SELECT unit_serial, COUNT(*) FROM baseline WHERE superseded_wall_time_s IS NULL "
                              "GROUP BY unit_serial").fetchall())
    assert current == {"SN1": 1, "SN2": 1}
    with pytest.raises(sqlite3.IntegrityError):            # the file itself refuses a second current one
        db.execute("INSERT INTO baseline (unit_serial, wall_time_s, windows, model_id, after_row_id, document) "
                   "VALUES ('SN1', 1.0, 1, 'm', 0, '{}')")
    db.close()


def test_a_failed_baseline_save_changes_nothing(tmp_path):
    """The supersede and the insert are one transaction: when the insert fails, the old
    baseline is still the current one, and the store goes on."""
    path = tmp_path / "a.sqlite"
    with HistoryStore(path) as store:
        first = store.save_baseline("SN1", UNIT_DOCUMENT, 1.0, 20, "m1")
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("CREATE TRIGGER refuse BEFORE INSERT ON baseline WHEN NEW.model_id = 'boom' "
               "BEGIN SELECT RAISE(ABORT, 'refused by the test'); END")
    db.close()
    with HistoryStore(path) as store:
        with pytest.raises(HistoryError) as info:
            store.save_baseline("SN1", UNIT_DOCUMENT, 2.0, 20, "boom")
        assert info.value.reason in ("unwritable", "corrupt", "locked") and store.last_error is info.value
        assert store.baseline("SN1") == first and store.baselines("SN1") == [first]
        again = store.save_baseline("SN1", UNIT_DOCUMENT, 3.0, 20, "m1")
        assert store.baseline("SN1") == again and len(store.baselines("SN1")) == 2
    with pytest.raises(TypeError), HistoryStore(path) as store:
        store.save_baseline("SN1", ["not", "a", "dict"], 1.0, 1, "m1")


def test_a_locked_store_refuses_a_baseline_with_the_typed_error(tmp_path):
    path = tmp_path / "a.sqlite"
    store = HistoryStore(path, busy_timeout_s=0.05)
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    with pytest.raises(HistoryError) as info:
        store.save_baseline("SN1", UNIT_DOCUMENT, 1.0, 20, "m1")
    assert info.value.reason == "locked"
    with pytest.raises(HistoryError) as info:
        store.append_event("SN1", "unit_seen")
    assert info.value.reason == "locked"
    other.execute("ROLLBACK")
    other.close()
    assert store.save_baseline("SN1", UNIT_DOCUMENT, 1.0, 20, "m1").current
    store.close()
    with pytest.raises(HistoryError) as info:
        store.baseline("SN1")
    assert info.value.reason == "closed"


def test_a_baseline_document_damaged_on_disk_is_the_typed_error(tmp_path):
    path = tmp_path / "a.sqlite"
    with HistoryStore(path) as store:
        store.save_baseline("SN1", UNIT_DOCUMENT, 1.0, 20, "m1")
    db = sqlite3.connect(path)
    db.execute("UPDATE baseline SET document = '{not json'")
    db.commit()
    db.close()
    with HistoryStore(path) as store:
        with pytest.raises(HistoryError) as info:
            store.baseline("SN1")
        assert info.value.reason == "corrupt" and "baseline" in info.value.detail


def test_retention_never_deletes_baselines_or_events(tmp_path):
    now = time.time()
    with HistoryStore(tmp_path / "a.sqlite", Retention(max_rows=5, max_age_s=60.0, prune_every=3)) as store:
        store.append_event("SN1", "unit_seen", wall_time_s=now - 1e6)
        old = store.save_baseline("SN1", UNIT_DOCUMENT, 0.0, 20, "m1", wall_time_s=now - 1e6)
        for i in range(40):
            store.append(row(i, unit="SN1", wall=now - 1e5 + i))          # all older than max_age_s
        new = store.save_baseline("SN1", UNIT_DOCUMENT, 10.0, 20, "m1", wall_time_s=now - 1e5)
        store.append_event("SN1", "commissioned", "20 windows", wall_time_s=now - 1e5)
        for i in range(40, 50):
            store.append(row(i, unit="SN1", wall=now - 1e5 + i))
        assert store.prune(now_wall_s=now) > 0 and store.count() == 0
        assert [b.id for b in store.baselines("SN1")] == [old.id, new.id]
        assert store.baseline("SN1") == new
        assert [e.kind for e in store.events("SN1")] == ["unit_seen", "commissioned"]
        assert store.append(row(50, unit="SN1")) > new.after_row_id      # ids are never reused


def test_events_round_trip_and_unknown_kinds_are_refused(tmp_path):
    path = tmp_path / "a.sqlite"
    with HistoryStore(path) as store:
        seen = store.append_event("SN1", "unit_seen")
        assert seen.kind == "unit_seen" and seen.detail == "" and math.isnan(seen.sim_time_s)
        store.append_event("SN2", "unit_seen", sim_time_s=5.0, wall_time_s=100.0)
        store.append_event("SN1", "commissioning_started", "service; 20 windows", 7.0)
        store.append_event("SN1", "commissioning_refused", "too few windows", 9.0)
        for kind in ("Unit_Seen", "commissioned ", "baseline", ""):
            with pytest.raises(ValueError):
                store.append_event("SN1", kind)
    with HistoryStore(path, readonly=True) as store:
        events = store.events()
        assert [(e.unit_serial, e.kind) for e in events] == [
            ("SN1", "unit_seen"), ("SN2", "unit_seen"), ("SN1", "commissioning_started"),
            ("SN1", "commissioning_refused")]
        assert events[0] == seen
        assert events[1].sim_time_s == 5.0 and events[1].wall_time_s == 100.0
        assert [(e.detail, e.sim_time_s) for e in store.events("SN1")[1:]] == [("service; 20 windows", 7.0),
                                                                                ("too few windows", 9.0)]
        assert store.events("SN9") == [] and store.knows_unit("SN2") and not store.knows_unit("SN9")
    assert set(EVENT_KINDS) == {"unit_seen", "commissioning_started", "commissioned", "commissioning_refused",
                                "commissioning_cancelled", "operational_baseline", "operational_baseline_refused",
                                "maintenance", "model_changed", "advice"}


# The schema that schema version 1 created, as it created it (the upgrade must take such files).
V1_SCHEMA = """
CREATE TABLE diagnosis (id INTEGER PRIMARY KEY AUTOINCREMENT, wall_time_s REAL NOT NULL, sim_time_s REAL NOT NULL,
    window_index INTEGER, model_id TEXT, verdict TEXT, clogging_pct REAL, clogging_sigma_pct REAL,
    clogging_level INTEGER, clogging_verdict TEXT, clogging_outcome TEXT, clogging_segment_start_h REAL,
    gain_loss_pct REAL, gain_loss_sigma_pct REAL, gain_loss_level INTEGER, gain_loss_verdict TEXT,
    gain_loss_outcome TEXT, gain_loss_segment_start_h REAL);
CREATE INDEX diagnosis_wall_time ON diagnosis (wall_time_s);
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT);
INSERT INTO meta VALUES ('created_wall_time_s', '1700000000.0');
INSERT INTO meta VALUES ('faults', 'clogging,gain_loss');
PRAGMA user_version = 1;
"""


def v1_store(path, rows=3, extra_sql=""):
    db = sqlite3.connect(path, isolation_level=None)
    db.executescript(V1_SCHEMA + extra_sql)
    db.execute("PRAGMA journal_mode = WAL")
    for i in range(rows):
        db.execute("INSERT INTO diagnosis (wall_time_s, sim_time_s, window_index, model_id, verdict, clogging_pct, "
                   "clogging_sigma_pct, clogging_level, clogging_verdict, clogging_outcome, clogging_segment_start_h) "
                   "VALUES (?, ?, ?, 'm1', 'diagnosed', ?, 0.15, 0, 'diagnosed', 'accepted', 0.0)",
                   (1700000000.0 + i, 3600.0 * i, i, 1.0 + i))
    db.close()
    return path


def test_a_version_1_file_is_read_as_it_is_read_only(tmp_path):
    path = v1_store(tmp_path / "eha.sqlite")
    with HistoryStore(path, readonly=True) as store:
        assert store.version == 1
        rows = store.rows()
        assert [r.faults["clogging"].magnitude_pct for r in rows] == [1.0, 2.0, 3.0]
        assert {r.unit_serial for r in rows} == {""} and [r.id for r in rows] == [1, 2, 3]
        assert [r.window_index for r in store.rows(limit=2, unit_serial="")] == [1, 2]
        assert store.rows(unit_serial="SN1") == [] and len(store.raw_rows()) == 3
        assert dict(zip(COLUMNS, store.raw_rows("")[0]))["unit_serial"] == ""
        assert store.baseline("SN1") is None and store.baselines() == [] and store.events() == []
        assert store.knows_unit("") and not store.knows_unit("SN1")
        for write in (lambda: store.append(row(9)), lambda: store.append_event("SN1", "unit_seen"),
                      lambda: store.save_baseline("SN1", UNIT_DOCUMENT, 1.0, 1, "m1")):
            with pytest.raises(HistoryError) as info:
                write()
            assert info.value.reason == "unwritable"
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA user_version").fetchone()[0] == 1        # reading changed nothing
    db.close()


def test_a_version_1_file_is_upgraded_keeping_every_row(tmp_path):
    path = v1_store(tmp_path / "eha.sqlite")
    with HistoryStore(path, readonly=True) as store:
        before = store.rows()
    with HistoryStore(path) as store:
        assert store.version == SCHEMA_VERSION == 3
        assert store.rows() == before and store.count() == 3
        assert store.append(row(3, unit="SN1")) == 4                   # the ids go on
        assert store.save_baseline("SN1", UNIT_DOCUMENT, 1.0, 20, "m1").after_row_id == 4
        store.append_event("SN1", "commissioned")
        assert [r.unit_serial for r in store.rows()] == ["", "", "", "SN1"]
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA user_version").fetchone()[0] == 3
    assert set(COLUMNS) == {c[1] for c in db.execute("PRAGMA table_info(diagnosis)")}
    assert db.execute("SELECT value FROM meta WHERE key = 'faults'").fetchone()[0] == "clogging,gain_loss"
    db.close()
    with HistoryStore(path, readonly=True) as store:                   # and it opens as version 3 again
        assert store.version == 3 and len(store.rows()) == 4 and store.baseline("SN1").current
        assert [e.kind for e in store.events("SN1")] == ["commissioned"]


def test_a_failed_upgrade_leaves_the_version_1_file_as_it_was(tmp_path):
    """The upgrade is one transaction: a file it cannot finish (here a table named baseline of
    another shape is in the way) stays a whole version-1 file."""
    path = v1_store(tmp_path / "eha.sqlite", extra_sql="CREATE TABLE baseline (x);")
    with pytest.raises(HistoryError):
        HistoryStore(path)
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA user_version").fetchone()[0] == 1
    assert "unit_serial" not in {c[1] for c in db.execute("PRAGMA table_info(diagnosis)")}
    assert db.execute("SELECT name FROM sqlite_master WHERE name = 'event'").fetchone() is None
    assert db.execute("SELECT COUNT(*) FROM diagnosis").fetchone()[0] == 3
    db.close()
    with HistoryStore(path, readonly=True) as store:
        assert len(store.rows()) == 3


def test_a_store_of_a_newer_schema_is_refused_read_only_too(tmp_path):
    path = v1_store(tmp_path / "eha.sqlite")
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.close()
    for readonly in (False, True):
        with pytest.raises(HistoryError) as info:
            HistoryStore(path, readonly=readonly)
        assert info.value.reason == "schema" and "newer" in info.value.detail
