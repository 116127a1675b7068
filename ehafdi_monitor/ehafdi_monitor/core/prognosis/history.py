"""The diagnosis history of one actuator: an embedded SQLite store that survives restarts.

One file per actuator (<dir>/<actuator>.sqlite; dir defaults to $ROS_HOME/ehafdi, else
~/.ros/ehafdi). WAL journal, one transaction per write, synchronous=FULL by default: a kill -9
loses at most the write under way, a power cut nothing committed.

The actuator position may see several physical units over its life, each known by its serial
(unit_serial, "" when not known). Schema version 2 keys everything by unit:

  diagnosis  one row per diagnosed (or refused) window, with its unit_serial (COLUMNS)
  baseline   the units' commissioned baselines, the current one of a serial with
             superseded_wall_time_s NULL; a new commissioning supersedes it and keeps it.
             after_row_id is the largest diagnosis id at commissioning: the rows after it are
             diagnosed against that baseline
  event      what happened to a unit (EVENT_KINDS): seen, commissioning started, done,
             refused, cancelled; maintenance; the model file changed
  meta       created_wall_time_s, faults

Retention (rows, optionally wall-clock age) prunes diagnosis rows only: baselines and events
are few and never pruned. A version-1 file (no units) opened writable is upgraded in one
transaction, its rows kept with unit_serial ""; opened read-only it is read as such, with no
baselines or events.

Failure behaviour: every method raises HistoryError and nothing else (its `reason` is one of
REASONS), and the store stays usable: a later append retries (a lock may have gone). The
monitor node catches HistoryError, reports it on /diagnostics and goes on from memory;
`last_error` keeps the latest failure for the status, cleared by the next success.

Pure (no rclpy).
"""

from __future__ import annotations

import json
import math
import os
import re
import sqlite3
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ehafdi_monitor.core.prognosis.trend import DIAGNOSED, FAULTS

SCHEMA_VERSION = 3
REASONS = ("corrupt", "locked", "unwritable", "schema", "closed")
_FAULT_FIELDS = (("pct", "REAL"), ("sigma_pct", "REAL"), ("level", "INTEGER"), ("verdict", "TEXT"),
                 ("outcome", "TEXT"), ("segment_start_h", "REAL"))
_ROW_FIELDS = (("wall_time_s", "REAL NOT NULL"), ("sim_time_s", "REAL NOT NULL"), ("window_index", "INTEGER"),
               ("model_id", "TEXT"), ("verdict", "TEXT"), ("unit_serial", "TEXT NOT NULL DEFAULT ''"),
               ("operating_h", "REAL"))
COLUMNS = ("id",) + tuple(n for n, _ in _ROW_FIELDS) + tuple(
    f"{fault}_{n}" for fault in FAULTS for n, _ in _FAULT_FIELDS)
BASELINE_COLUMNS = ("id", "unit_serial", "wall_time_s", "sim_time_s", "windows", "model_id", "after_row_id",
                    "document", "superseded_wall_time_s")
EVENT_COLUMNS = ("id", "unit_serial", "wall_time_s", "sim_time_s", "kind", "detail")
EVENT_KINDS = ("unit_seen", "commissioning_started", "commissioned", "commissioning_refused",
               "commissioning_cancelled", "operational_baseline", "operational_baseline_refused", "maintenance",
               "model_changed", "advice")
# the tables schema version 2 adds to version 1 (ids never reused: after_row_id stays meaningful)
_V2_TABLES = (
    ("CREATE TABLE IF NOT EXISTS baseline (id INTEGER PRIMARY KEY AUTOINCREMENT, unit_serial TEXT NOT NULL, "
     "wall_time_s REAL NOT NULL, sim_time_s REAL, windows INTEGER NOT NULL, model_id TEXT NOT NULL, "
     "after_row_id INTEGER NOT NULL, document TEXT NOT NULL, superseded_wall_time_s REAL)"),
    # at most one current baseline per serial, whatever writes the file
    ("CREATE UNIQUE INDEX IF NOT EXISTS baseline_current ON baseline (unit_serial) "
     "WHERE superseded_wall_time_s IS NULL"),
    "CREATE INDEX IF NOT EXISTS baseline_unit ON baseline (unit_serial)",
    ("CREATE TABLE IF NOT EXISTS event (id INTEGER PRIMARY KEY AUTOINCREMENT, unit_serial TEXT NOT NULL, "
     "wall_time_s REAL NOT NULL, sim_time_s REAL, kind TEXT NOT NULL, detail TEXT NOT NULL DEFAULT '')"),
    "CREATE INDEX IF NOT EXISTS event_unit ON event (unit_serial)",
    "CREATE INDEX IF NOT EXISTS diagnosis_unit ON diagnosis (unit_serial)",
)


class HistoryError(Exception):
    """The store cannot be used: corrupt, locked, unwritable, of an unknown schema, or closed."""

    def __init__(self, reason: str, path, detail: str):
        self.reason, self.path, self.detail = reason, str(path), detail
        super().__init__(f"history store {path}: {reason}: {detail}")


@dataclass(frozen=True)
class FaultRecord:
    """One fault of one diagnosis, with what the prognoser did with it."""
    magnitude_pct: float
    sigma_pct: float = math.nan
    level: int = -1
    verdict: str = DIAGNOSED
    outcome: str = ""                          # core.prognosis OUTCOMES, after the update
    segment_start_h: float = math.nan          # the prognoser's segment start after the update


@dataclass(frozen=True)
class HistoryRow:
    """One diagnosed (or refused) step-test window."""
    wall_time_s: float                         # time.time() when stored
    sim_time_s: float                          # the ROS (possibly simulated) time of the window
    window_index: int
    model_id: str
    verdict: str
    faults: Mapping[str, FaultRecord] = field(default_factory=dict)
    id: int | None = None                      # given by the store
    unit_serial: str = ""                      # the unit diagnosed, "" when not known
    operating_h: float = math.nan              # the unit's operating time (core.prognosis.operating)

    @property
    def t_h(self) -> float:
        return self.sim_time_s / 3600.0

    @property
    def trend_h(self) -> float:
        """The time the trend ran on: the operating time, or the clock's in rows from before it
        was stored."""
        return self.operating_h if math.isfinite(self.operating_h) else self.t_h


@dataclass(frozen=True)
class BaselineRecord:
    """One commissioned baseline of a unit, as stored."""
    id: int
    unit_serial: str
    wall_time_s: float                         # time.time() of the commissioning
    sim_time_s: float                          # ROS time of its last window (NaN if not given)
    windows: int                               # the windows it was learned from
    model_id: str
    after_row_id: int                          # diagnosis rows with a larger id are diagnosed against it
    document: dict = field(hash=False)         # the baseline itself (the monitor's UnitModel.to_dict())
    superseded_wall_time_s: float | None = None   # when a newer commissioning replaced it

    @property
    def current(self) -> bool:
        return self.superseded_wall_time_s is None


@dataclass(frozen=True)
class EventRecord:
    """Something that happened to a unit (kind: one of EVENT_KINDS)."""
    id: int
    unit_serial: str
    wall_time_s: float
    sim_time_s: float                          # NaN if not given
    kind: str
    detail: str = ""


@dataclass(frozen=True)
class Retention:
    """At most max_rows rows and, if max_age_s is set, none older (wall clock) than that;
    pruned every prune_every appends, so the file holds at most max_rows + prune_every rows."""
    max_rows: int = 200_000
    max_age_s: float | None = None
    prune_every: int = 100

    def __post_init__(self):
        if self.max_rows < 1 or self.prune_every < 1 or (self.max_age_s is not None and self.max_age_s <= 0):
            raise ValueError("Retention: max_rows >= 1, prune_every >= 1, max_age_s > 0 or None")


def default_history_dir(environ: Mapping[str, str] | None = None) -> Path:
    """$ROS_HOME/ehafdi, or ~/.ros/ehafdi when ROS_HOME is unset."""
    env = os.environ if environ is None else environ
    ros_home = env.get("ROS_HOME")
    return (Path(ros_home).expanduser() if ros_home else Path.home() / ".ros") / "ehafdi"


def store_name(actuator: str) -> str:
    """A file name for an actuator (a namespace such as /left_aileron or /a/b)."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", ".", actuator.strip("/")).strip(".")
    return (name or "actuator") + ".sqlite"


def history_dir(directory: str | os.PathLike | None = None) -> Path:
    """The folder of the stores: `directory` if given, else default_history_dir()."""
    return Path(directory).expanduser() if directory else default_history_dir()


def history_path(actuator: str, directory: str | os.PathLike | None = None) -> Path:
    """The store file of an actuator."""
    return history_dir(directory) / store_name(actuator)


def _classify(error: BaseException) -> str:
    text = str(error).lower()
    if "locked" in text or "busy" in text:
        return "locked"
    if isinstance(error, sqlite3.DatabaseError) and (
            "not a database" in text or "malformed" in text or "corrupt" in text or "disk image" in text):
        return "corrupt"
    return "unwritable"


class HistoryStore:
    """The SQLite file of one actuator. Use HistoryStore.for_actuator() or HistoryStore(path)."""

    def __init__(self, path: str | os.PathLike, retention: Retention | None = None, *, readonly: bool = False,
                 busy_timeout_s: float = 0.2, synchronous: str = "FULL"):
        self.path = Path(path)
        self.retention = retention or Retention()
        self.readonly = readonly
        self.last_error: HistoryError | None = None
        self.version = 0                     # the file's schema version (1: a version-1 file read-only)
        self._appends = 0
        self._stored: int | None = None      # rows as this writer keeps count (see stored())
        self._db: sqlite3.Connection | None = None
        if synchronous not in ("NORMAL", "FULL", "EXTRA"):
            raise ValueError("synchronous: NORMAL, FULL or EXTRA")
        try:
            self._open(busy_timeout_s, synchronous)
        except HistoryError:
            self.close()
            raise
        except (sqlite3.Error, OSError) as error:
            self.close()
            raise HistoryError(_classify(error), self.path, str(error)) from None

    @classmethod
    def for_actuator(cls, actuator: str, directory: str | os.PathLike | None = None, **options) -> HistoryStore:
        """The store of an actuator in `directory` (default: default_history_dir())."""
        folder = history_dir(directory)
        if not options.get("readonly"):
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as error:
                raise HistoryError("unwritable", folder, f"cannot create the folder: {error}") from None
        return cls(folder / store_name(actuator), **options)

    def _open(self, busy_timeout_s: float, synchronous: str) -> None:
        if self.readonly:
            if not self.path.is_file():
                raise HistoryError("unwritable", self.path, "no such store file")
            uri = f"file:{self.path}?mode=ro"
            self._db = sqlite3.connect(uri, uri=True, timeout=busy_timeout_s, isolation_level=None)
        else:
            if self.path.is_dir():
                raise HistoryError("unwritable", self.path, "is a folder")
            self._db = sqlite3.connect(self.path, timeout=busy_timeout_s, isolation_level=None)
        db = self._db
        db.execute(f"PRAGMA busy_timeout = {int(busy_timeout_s * 1000)}")
        check = db.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            raise HistoryError("corrupt", self.path, f"integrity check: {check}")
        version = self._check_version()
        if self.readonly:
            if version not in (1, 2, SCHEMA_VERSION):
                raise HistoryError("schema", self.path, f"schema version {version}, expected {SCHEMA_VERSION}")
            self.version = version
            return
        if db.execute("PRAGMA journal_mode = WAL").fetchone()[0].lower() != "wal":
            raise HistoryError("unwritable", self.path, "cannot switch to WAL mode")
        db.execute(f"PRAGMA synchronous = {synchronous}")
        if version < SCHEMA_VERSION:
            self._upgrade()
        self.version = SCHEMA_VERSION

    def _check_version(self) -> int:
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        if version > SCHEMA_VERSION:
            raise HistoryError("schema", self.path, f"schema version {version} is newer than this "
                                                    f"program's {SCHEMA_VERSION}")
        return version

    def _upgrade(self) -> None:
        """Create the tables of a new file, or upgrade a version-1 or -2 file, in one transaction."""
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            version = self._check_version()          # again, under the lock: another process may have done it
            if version == 0:
                columns = [f"{n} {kind}" for n, kind in _ROW_FIELDS] + [
                    f"{fault}_{n} {kind}" for fault in FAULTS for n, kind in _FAULT_FIELDS]
                db.execute("CREATE TABLE IF NOT EXISTS diagnosis (id INTEGER PRIMARY KEY AUTOINCREMENT, "
                           + ", ".join(columns) + ")")
                db.execute("CREATE INDEX IF NOT EXISTS diagnosis_wall_time ON diagnosis (wall_time_s)")
                db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
                db.execute("INSERT OR REPLACE INTO meta VALUES ('created_wall_time_s', ?)", (str(time.time()),))
                db.execute("INSERT OR REPLACE INTO meta VALUES ('faults', ?)", (",".join(FAULTS),))
            elif version == 1:                       # the rows of a version-1 file are of no known unit
                db.execute("ALTER TABLE diagnosis ADD COLUMN unit_serial TEXT NOT NULL DEFAULT ''")
                db.execute("INSERT OR REPLACE INTO meta VALUES ('upgraded_from_1_wall_time_s', ?)",
                           (str(time.time()),))
            if version in (1, 2):                    # their rows ran the trend on the clock
                db.execute("ALTER TABLE diagnosis ADD COLUMN operating_h REAL")
            if version < SCHEMA_VERSION:
                for statement in _V2_TABLES:
                    db.execute(statement)
                db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            db.execute("COMMIT")
        except BaseException:
            _rollback(db)
            raise

    # -- writing ---------------------------------------------------------------------------

    def _run(self, action, write: bool = False):
        if self._db is None:
            raise HistoryError("closed", self.path, "the store is closed")
        try:
            if write and self.version < 2:
                raise HistoryError("unwritable", self.path, f"a schema version {self.version} store "
                                                            f"opened read-only")
            result = action(self._db)
        except HistoryError as error:
            self.last_error = error
            raise
        except (sqlite3.Error, OSError) as error:
            self.last_error = HistoryError(_classify(error), self.path, str(error))
            raise self.last_error from None
        self.last_error = None
        return result

    def append(self, row: HistoryRow) -> int:
        """Store one diagnosis (its own transaction, durable on return); returns its id."""
        values = [row.wall_time_s, row.sim_time_s, row.window_index, row.model_id, row.verdict, str(row.unit_serial),
                  _real(row.operating_h)]
        for fault in FAULTS:
            f = row.faults.get(fault)
            values += ([None] * len(_FAULT_FIELDS) if f is None else
                       [_real(f.magnitude_pct), _real(f.sigma_pct), int(f.level), f.verdict, f.outcome,
                        _real(f.segment_start_h)])
        sql = f"INSERT INTO diagnosis ({', '.join(COLUMNS[1:])}) VALUES ({', '.join('?' * len(values))})"
        row_id = self._run(lambda db: db.execute(sql, values).lastrowid, write=True)
        self._appends += 1
        if self._stored is not None:
            self._stored += 1
        if self._appends % self.retention.prune_every == 0:
            self.prune()
        return int(row_id)

    def prune(self, now_wall_s: float | None = None) -> int:
        """Apply the retention now to the diagnosis rows (never to baselines or events); returns
        the rows deleted."""
        r = self.retention

        def run(db):
            deleted = db.execute("DELETE FROM diagnosis WHERE id <= (SELECT MAX(id) FROM diagnosis) - ?",
                                 (r.max_rows,)).rowcount
            if r.max_age_s is not None:
                now = time.time() if now_wall_s is None else now_wall_s
                deleted += db.execute("DELETE FROM diagnosis WHERE wall_time_s < ?", (now - r.max_age_s,)).rowcount
            return deleted
        self._stored = None            # counted again when next asked
        return self._run(run)

    def save_baseline(self, unit_serial: str, document: dict, sim_time_s: float, windows: int, model_id: str,
                      wall_time_s: float | None = None) -> BaselineRecord:
        """Store a unit's new baseline (document: a JSON-serialisable dict, the monitor's
        UnitModel.to_dict()). In one transaction the serial's current baseline, if any, is marked
        superseded (and kept) and this one becomes current; after_row_id is the largest diagnosis
        id now. A document that is not a dict or not JSON-serialisable is a TypeError/ValueError."""
        if not isinstance(document, dict):
            raise TypeError(f"a baseline document is a dict, not {type(document).__name__}")
        text = json.dumps(document)
        wall = time.time() if wall_time_s is None else float(wall_time_s)
        serial = str(unit_serial)

        def run(db):
            db.execute("BEGIN IMMEDIATE")
            try:
                after = int(db.execute("SELECT COALESCE(MAX(id), 0) FROM diagnosis").fetchone()[0])
                db.execute("UPDATE baseline SET superseded_wall_time_s = ? "
                           "WHERE unit_serial = ? AND superseded_wall_time_s IS NULL", (wall, serial))
                new_id = db.execute(
                    "INSERT INTO baseline (unit_serial, wall_time_s, sim_time_s, windows, model_id, after_row_id, "
                    "document) VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (serial, wall, _real(sim_time_s), int(windows), str(model_id), after, text)).lastrowid
                db.execute("COMMIT")
            except BaseException:
                _rollback(db)
                raise
            return BaselineRecord(int(new_id), serial, wall, _nan(_real(sim_time_s)), int(windows), str(model_id),
                                  after, json.loads(text))
        return self._run(run, write=True)

    def append_event(self, unit_serial: str, kind: str, detail: str = "", sim_time_s: float = math.nan,
                     wall_time_s: float | None = None) -> EventRecord:
        """Store what happened to a unit; kind must be one of EVENT_KINDS (else ValueError)."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"event kind {kind!r}: one of {', '.join(EVENT_KINDS)}")
        wall = time.time() if wall_time_s is None else float(wall_time_s)
        values = (str(unit_serial), wall, _real(sim_time_s), kind, str(detail))
        new_id = self._run(lambda db: db.execute(
            "INSERT INTO event (unit_serial, wall_time_s, sim_time_s, kind, detail) VALUES (?, ?, ?, ?, ?)",
            values).lastrowid, write=True)
        return EventRecord(int(new_id), values[0], wall, _nan(values[2]), kind, values[4])

    # -- reading ---------------------------------------------------------------------------

    def count(self) -> int:
        """The rows in the file now, of every unit (a scan of the table: milliseconds at max_rows)."""
        return int(self._run(lambda db: db.execute("SELECT COUNT(*) FROM diagnosis").fetchone()[0]))

    def stored(self) -> int:
        """The rows as this writer keeps count: counted once, then kept with its own appends and
        counted again after each prune, so that a monitor need not scan the table at every window."""
        if self._stored is None:
            self._stored = self.count()
        return self._stored

    def _select(self, unit_serial: str | None, after_id: int | None) -> tuple[str, list]:
        # a version-1 file (read-only) has no unit_serial column: its rows are of unit ""
        serial = "unit_serial" if self.version >= 2 else "''"
        stand_in = {"unit_serial": serial, "operating_h": "operating_h" if self.version >= 3 else "NULL"}
        columns = ", ".join(f"{stand_in[c]} AS {c}" if c in stand_in else c for c in COLUMNS)
        where, params = [], []
        if unit_serial is not None:
            where.append(f"{serial} = ?")
            params.append(str(unit_serial))
        if after_id is not None:
            where.append("id > ?")
            params.append(int(after_id))
        return f"SELECT {columns} FROM diagnosis" + (" WHERE " + " AND ".join(where) if where else ""), params

    def rows(self, limit: int | None = None, unit_serial: str | None = None, *, after_id: int | None = None) -> list:
        """The stored rows, oldest first: of one unit when unit_serial is given, with an id above
        after_id when given; with limit, only the most recent `limit` of those."""
        sql, params = self._select(unit_serial, after_id)
        if limit is not None:
            sql = f"SELECT * FROM ({sql} ORDER BY id DESC LIMIT {int(limit)})"
        return [_row(values) for values in
                self._run(lambda db: db.execute(sql + " ORDER BY id", params).fetchall())]

    def raw_rows(self, unit_serial: str | None = None) -> Iterable[tuple]:
        """Every row (of one unit when unit_serial is given) as a tuple in COLUMNS order, oldest
        first (for export)."""
        sql, params = self._select(unit_serial, None)
        return self._run(lambda db: db.execute(sql + " ORDER BY id", params).fetchall())

    def baseline(self, unit_serial: str) -> BaselineRecord | None:
        """The unit's current baseline, None when it has none."""
        found = self._baselines(" WHERE unit_serial = ? AND superseded_wall_time_s IS NULL ORDER BY id DESC LIMIT 1",
                                [str(unit_serial)])
        return found[0] if found else None

    def baselines(self, unit_serial: str | None = None) -> list:
        """Every baseline (of one unit when unit_serial is given), superseded ones included, oldest first."""
        if unit_serial is None:
            return self._baselines(" ORDER BY id", [])
        return self._baselines(" WHERE unit_serial = ? ORDER BY id", [str(unit_serial)])

    def _baselines(self, tail: str, params: list) -> list:
        def run(db):
            if self.version < 2:
                return []
            values = db.execute(f"SELECT {', '.join(BASELINE_COLUMNS)} FROM baseline" + tail, params).fetchall()
            return [self._baseline_record(v) for v in values]
        return self._run(run)

    def _baseline_record(self, values: Sequence) -> BaselineRecord:
        b = dict(zip(BASELINE_COLUMNS, values))
        try:
            document = json.loads(b["document"])
        except (TypeError, ValueError) as error:
            raise HistoryError("corrupt", self.path, f"baseline {b['id']}: unreadable document: {error}") from None
        if not isinstance(document, dict):
            raise HistoryError("corrupt", self.path, f"baseline {b['id']}: its document is not an object")
        return BaselineRecord(int(b["id"]), b["unit_serial"], float(b["wall_time_s"]), _nan(b["sim_time_s"]),
                              int(b["windows"]), b["model_id"], int(b["after_row_id"]), document,
                              None if b["superseded_wall_time_s"] is None else float(b["superseded_wall_time_s"]))

    def events(self, unit_serial: str | None = None) -> list:
        """Every event (of one unit when unit_serial is given), oldest first."""
        tail, params = (" ORDER BY id", []) if unit_serial is None else (" WHERE unit_serial = ? ORDER BY id",
                                                                          [str(unit_serial)])

        def run(db):
            if self.version < 2:
                return []
            return [EventRecord(int(i), serial, float(wall), _nan(sim), kind, detail or "")
                    for i, serial, wall, sim, kind, detail in
                    db.execute(f"SELECT {', '.join(EVENT_COLUMNS)} FROM event" + tail, params).fetchall()]
        return self._run(run)

    def knows_unit(self, unit_serial: str) -> bool:
        """Whether the store holds anything of this serial: a row, a baseline or an event."""
        serial = str(unit_serial)

        def run(db):
            if self.version < 2:
                return serial == "" and db.execute("SELECT EXISTS (SELECT 1 FROM diagnosis)").fetchone()[0] == 1
            return db.execute("SELECT EXISTS (SELECT 1 FROM diagnosis WHERE unit_serial = ?) "
                              "OR EXISTS (SELECT 1 FROM baseline WHERE unit_serial = ?) "
                              "OR EXISTS (SELECT 1 FROM event WHERE unit_serial = ?)",
                              (serial, serial, serial)).fetchone()[0] == 1
        return self._run(run)

    def close(self) -> None:
        if self._db is not None:
            try:
                self._db.close()
            except sqlite3.Error:
                pass
            self._db = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _rollback(db: sqlite3.Connection) -> None:
    try:
        db.execute("ROLLBACK")
    except sqlite3.Error:          # no transaction left to roll back: the original error matters
        pass


def _real(value) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _nan(value) -> float:
    return math.nan if value is None else float(value)


def _row(values: Sequence) -> HistoryRow:
    base = dict(zip(COLUMNS, values))
    faults = {}
    for fault in FAULTS:
        get = {n: base[f"{fault}_{n}"] for n, _ in _FAULT_FIELDS}
        if get["verdict"] is None and get["pct"] is None:
            continue
        faults[fault] = FaultRecord(_nan(get["pct"]), _nan(get["sigma_pct"]),
                                    -1 if get["level"] is None else int(get["level"]), get["verdict"] or "",
                                    get["outcome"] or "", _nan(get["segment_start_h"]))
    return HistoryRow(wall_time_s=base["wall_time_s"], sim_time_s=base["sim_time_s"],
                      window_index=base["window_index"], model_id=base["model_id"] or "",
                      verdict=base["verdict"] or "", faults=faults, id=base["id"],
                      unit_serial=base["unit_serial"] or "", operating_h=_nan(base["operating_h"]))


def current_segment(rows: Sequence[HistoryRow], fault: str) -> list:
    """The rows of the fault's current prognosis segment: from the last row back while the
    time does not increase backwards (a restarted clock ends it) and stays at or after the
    segment start the last row recorded."""
    if not rows:
        return []
    start = math.nan
    for row in reversed(rows):
        record = row.faults.get(fault)
        if record is not None and math.isfinite(record.segment_start_h):
            start = record.segment_start_h
            break
    picked, later = [], math.inf
    for row in reversed(rows):
        if row.trend_h > later or (math.isfinite(start) and row.trend_h < start - 1e-9):
            break
        picked.append(row)
        later = row.trend_h
    return picked[::-1]


def resume(prognoser, rows: Sequence[HistoryRow], since_h: dict | None = None) -> dict:
    """Rebuild a core.prognosis.Prognoser from stored rows (for example store.rows(limit=...)):
    replays each fault's current segment in order. since_h: per fault, the time a segment began
    that the rows may not show yet (a maintenance action), in hours of the clock: only later rows
    are replayed. The trend runs on each row's trend_h. Returns {fault: diagnoses replayed}."""
    replayed = {}
    for fault, fault_prognoser in prognoser.faults.items():
        n = 0
        start_h = (since_h or {}).get(fault)
        segment = current_segment(rows, fault)
        if start_h is not None:
            segment = [row for row in segment if row.t_h >= start_h]
            fault_prognoser.reset(segment[0].trend_h if segment else math.nan, "maintenance")
        for row in segment:
            record = row.faults.get(fault)
            if record is not None:
                fault_prognoser.update(row.trend_h, record.magnitude_pct, record.sigma_pct, record.verdict)
                n += 1
        replayed[fault] = n
    return replayed


__all__ = [
    "BASELINE_COLUMNS",
    "COLUMNS",
    "EVENT_COLUMNS",
    "EVENT_KINDS",
    "REASONS",
    "SCHEMA_VERSION",
    "BaselineRecord",
    "EventRecord",
    "FaultRecord",
    "HistoryError",
    "HistoryRow",
    "HistoryStore",
    "Retention",
    "current_segment",
    "default_history_dir",
    "history_dir",
    "history_path",
    "resume",
    "store_name",
]
