"""Evidence of the monitor's alarms: the raw data around each one, kept as an MCAP file.

The monitor node hands every message it wants kept to an EvidenceRing as the bytes it received
or published (ROS 2 CDR), with a time of the ROS clock. The raw sensor blocks are kept in a ring
of the feature node, which receives them anyway, and packed for the monitor when it writes a file
(pack_blocks, unpack_blocks): a subscription of its own to every block would cost the monitor
more than all the rest of the evidence. AlarmWatch says which diagnoses and
statuses are alarms: a fault level that rises, a verdict that becomes unknown, a status that
turns ERROR. EvidenceRecorder decides the span of each file: from pre_s before the alarm to
post_s after it, one file for alarms within post_s of each other. EvidenceWriter writes the
files on a thread of its own, from a bounded queue, so that nothing waits for a disk on the
diagnosis path: MCAP with the ros2 profile, each topic's schema its ros2msg definition (the
.msg texts concatenated as rosbag2 does, full_definition), so that rosbag2, Foxglove and
PlotJuggler read them. It keeps the folder within max_files and max_mb, oldest first; a disk
that is full or read-only is reported, never raised.

Pure: no rclpy, no clock read (times come in as arguments); the mcap package is imported by the
writer's thread only.
"""

from __future__ import annotations

import heapq
import json
import os
import queue
import re
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Callable, Mapping, NamedTuple

EVIDENCE_METADATA = "ehafdi_evidence"   # the name of the files' metadata record
EVIDENCE_FORMAT = "ehafdi-evidence 1"
MAX_EXTRA_SPAN_S = 30.0      # alarms merged into one file may stretch it this far beyond pre_s + post_s
RING_MAX_BYTES = 64 << 20    # of messages kept for evidence per monitor, whatever the rates
# one message larger than this is no message of a working node set (a features message at the
# 65,536 samples a window may hold is 1 MiB): not kept, so that a flood of them cannot hold memory
RING_MAX_MESSAGE_BYTES = 4 << 20
QUEUE_FILES = 4              # files waiting for the writer; more are dropped (and counted), never waited for
YIELD_EVERY = 64             # messages the writer packs before it lets another thread take the interpreter
CHUNK_BYTES = 1 << 20
MSG_DELIMITER = "=" * 80


# ---- message definitions --------------------------------------------------------------------

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
               "int64", "uint64", "string", "wstring"}
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


def _dependencies(text: str, package: str) -> list[str]:
    """The message types a .msg text's fields use, as rosbag2 finds them (sorted, package-qualified)."""
    found = set()
    for name in _FIELD_TYPE.findall(text):
        if name in _PRIMITIVES:
            continue
        found.add(name if "/" in name else f"{package}/{name}")
    return sorted(found)


def full_definition(type_name: str, read_msg: Callable[[str, str], str]) -> str:
    """The ros2msg schema of a type ("pkg/msg/Name"): its .msg text, then every type it depends on,
    depth first, each after a line of 80 '=' and "MSG: pkg/Name", as rosbag2's
    LocalMessageDefinitionSource writes them. read_msg(package, name) returns a .msg file's text."""
    seen: set[str] = set()

    def text_of(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f"the definition of {type_name} nests too deep")
        parts = name.split("/")
        package, short = parts[0], parts[-1]
        text = read_msg(package, short)
        out = text
        for dependency in _dependencies(text, package):
            key = "/".join((dependency.split("/")[0], dependency.split("/")[-1]))
            if key not in seen:
                seen.add(key)
                out += f"\n{MSG_DELIMITER}\nMSG: {dependency}\n" + text_of(dependency, depth - 1)
        return out

    return text_of(type_name, 50)


# ---- what the monitor keeps, and when it writes it -------------------------------------------

class Kept(NamedTuple):
    t_ns: int
    data: bytes


@dataclass(frozen=True)
class EvidenceConfig:
    enabled: bool = True
    directory: str = ""             # where the files go (the node resolves the default)
    pre_s: float = 10.0
    post_s: float = 2.0
    max_files: int = 100
    max_mb: float = 500.0

    @property
    def keep_s(self) -> float:
        """What the ring keeps: the pre-alarm span, the post-alarm span and a margin."""
        return self.pre_s + self.post_s + 1.0


class EvidenceRing:
    """The serialised messages of every topic over the last keep_s (and, for latched topics, the
    last one before: the state a file starts in), bounded in bytes."""

    def __init__(self, keep_s: float, latched=(), max_bytes: int = RING_MAX_BYTES,
                 max_message_bytes: int = RING_MAX_MESSAGE_BYTES):
        self.keep_ns = int(keep_s * 1e9)
        self.latched = frozenset(latched)
        self.max_bytes = int(max_bytes)
        self.max_message_bytes = int(max_message_bytes)
        self.topics: dict[str, deque] = {}
        self.before: dict[str, Kept] = {}
        self.bytes = 0
        self.hold_from_ns: int | None = None     # a file being collected needs everything from here
        self.dropped = 0                         # messages dropped: too large, or to keep within max_bytes
        self._newest = -(2 ** 63)

    def add(self, topic: str, t_ns: int, data: bytes) -> None:
        if len(data) > self.max_message_bytes:
            self.dropped += 1
            return
        kept = self.topics.get(topic)
        if kept is None:
            kept = self.topics[topic] = deque()
        kept.append(Kept(t_ns, data))
        self.bytes += len(data)
        if t_ns > self._newest:
            self._newest = t_ns
        cutoff = self._newest - self.keep_ns
        if self.hold_from_ns is not None:
            cutoff = min(cutoff, self.hold_from_ns)
        while kept and kept[0].t_ns < cutoff:
            self._pop(topic, kept)
        while self.bytes > self.max_bytes and kept:
            self._pop(topic, kept)
            self.dropped += 1

    def _pop(self, topic: str, kept: deque) -> None:
        old = kept.popleft()
        self.bytes -= len(old.data)
        if topic in self.latched:
            self.before[topic] = old

    def snapshot(self) -> tuple[dict, dict]:
        """Copies of what is kept ({topic: [Kept]}, {topic: Kept before}): cheap, for the writer."""
        return {topic: list(kept) for topic, kept in self.topics.items()}, dict(self.before)

    def clear(self) -> None:
        self.topics.clear()
        self.before.clear()
        self.bytes = 0
        self.hold_from_ns = None

    def set_keep(self, keep_s: float) -> None:
        self.keep_ns = int(keep_s * 1e9)



# ---- the sensor blocks, kept by the feature node and asked for by the monitor ------------------

class PackedBlocks(NamedTuple):
    """A span's sensor blocks as the EvidenceBlocks service carries them."""

    streams: bytes                 # per block: the index of its topic in the topics asked for
    stamps_ns: list
    sizes: list
    data: bytes                    # the blocks' bytes, one after another
    message: str                   # '' when they cover the span; else what is missing


def pack_blocks(ring: EvidenceRing, topics, from_ns: int, to_ns: int, period_ns: int = 0) -> PackedBlocks:
    """The blocks of the ring's topics (in the order given) whose stamp is in [from_ns, to_ns], in
    time order per topic; message says so when the ring no longer reaches back to from_ns (more
    than period_ns, one block, after it)."""
    streams, stamps, sizes, parts, late = bytearray(), [], [], [], []
    for index, topic in enumerate(topics):
        kept = ring.topics.get(topic, ())
        if kept and kept[0].t_ns > from_ns + period_ns and from_ns < to_ns:
            late.append(f"{topic} from {(kept[0].t_ns - from_ns) / 1e9:.1f} s into the span")
        for k in kept:
            if from_ns <= k.t_ns <= to_ns:
                streams.append(index)
                stamps.append(k.t_ns)
                sizes.append(len(k.data))
                parts.append(k.data)
    message = ("blocks kept only " + ", ".join(late) + " (evidence_keep_s of the feature node)") if late else ""
    return PackedBlocks(bytes(streams), stamps, sizes, b"".join(parts), message)


def check_packed(streams, stamps_ns, sizes, data, topics) -> None:
    """ValueError if a packed span's fields do not fit together (a reply that is not such a span)."""
    if not len(streams) == len(stamps_ns) == len(sizes) or sum(sizes) != len(data):
        raise ValueError(f"{len(streams)} blocks, {len(stamps_ns)} stamps, {len(sizes)} sizes for "
                         f"{len(data)} bytes: not one span of blocks")
    if len(streams) and max(streams) >= len(topics):
        raise ValueError(f"stream {max(streams)} of {len(topics)} topics")


def unpack_blocks(streams, stamps_ns, sizes, data, topics) -> dict:
    """{topic: [Kept]} of a packed span, each block's topic the one of its index in topics;
    ValueError as check_packed."""
    check_packed(streams, stamps_ns, sizes, data, topics)
    streams, data = bytes(streams), memoryview(bytes(data))
    out: dict = {topic: [] for topic in topics}
    offset = 0
    for stream, t_ns, size in zip(streams, stamps_ns, sizes):
        out[topics[stream]].append(Kept(int(t_ns), bytes(data[offset:offset + size])))
        offset += size
    return out


class Alarm(NamedTuple):
    t_ns: int                      # ROS clock
    reason: str
    wall_s: float = float("nan")   # wall clock, for the file's name


@dataclass
class EvidenceSpan:
    """One file's span and the alarms it holds."""

    start_ns: int
    end_ns: int
    alarms: list = field(default_factory=list)
    on_demand: bool = False

    @property
    def reasons(self) -> str:
        return "; ".join(a.reason for a in self.alarms)


class EvidenceRecorder:
    """Which span each file holds: pre_s before its first alarm to post_s after its last, alarms
    within post_s of each other in one file (at most MAX_EXTRA_SPAN_S more than a lone alarm's)."""

    def __init__(self, pre_s: float, post_s: float, max_extra_span_s: float = MAX_EXTRA_SPAN_S):
        self.configure(pre_s, post_s)
        self.max_extra_ns = int(max_extra_span_s * 1e9)
        self.pending: EvidenceSpan | None = None
        self.alarms = 0
        self.merged = 0

    def configure(self, pre_s: float, post_s: float) -> None:
        self.pre_ns, self.post_ns = int(pre_s * 1e9), int(post_s * 1e9)

    def alarm(self, t_ns: int, reason: str, wall_s: float = float("nan")) -> EvidenceSpan | None:
        """An alarm at t_ns: merged into the file being collected, or a new file begun; a file
        that can grow no further is returned, to be written now."""
        self.alarms += 1
        done = None
        p = self.pending
        if p is not None:
            if t_ns <= p.end_ns and t_ns + self.post_ns - p.start_ns <= self.pre_ns + self.post_ns + self.max_extra_ns:
                p.alarms.append(Alarm(t_ns, reason, wall_s))
                p.end_ns = max(p.end_ns, t_ns + self.post_ns)
                self.merged += 1
                return None
            done, p.end_ns = p, min(p.end_ns, t_ns)
        self.pending = EvidenceSpan(t_ns - self.pre_ns, t_ns + self.post_ns, [Alarm(t_ns, reason, wall_s)])
        return done

    def due(self, now_ns: int) -> EvidenceSpan | None:
        """The file being collected, once its span has passed."""
        p = self.pending
        if p is not None and now_ns >= p.end_ns:
            self.pending = None
            return p
        return None

    def flush(self) -> EvidenceSpan | None:
        """The file being collected, as far as it goes (at shutdown)."""
        p, self.pending = self.pending, None
        return p

    def now(self, t_ns: int, reason: str = "on demand", wall_s: float = float("nan")) -> EvidenceSpan:
        """A file of the last pre_s, now (the ~/save_evidence service)."""
        return EvidenceSpan(t_ns - self.pre_ns, t_ns, [Alarm(t_ns, reason, wall_s)], on_demand=True)

    @property
    def hold_from_ns(self) -> int | None:
        return None if self.pending is None else self.pending.start_ns


class AlarmWatch:
    """Which diagnoses and statuses are alarms: a fault level above the last one (level 0 before
    any; the confirmed level where one is given, else the window's named one), a verdict that
    becomes 'unknown', a status whose level becomes ERROR."""

    ERROR = 2

    def __init__(self):
        self.levels: dict[str, int] = {}
        self.verdict = ""
        self.status_levels: dict[str, int] = {}

    def diagnosis(self, d, confirmed: Mapping[str, int] | None = None) -> list[str]:
        """d: a core.diagnosis.Diagnosis; confirmed: the fault levels confirmed with it
        (core.health.confirmation), which are then the levels watched instead of the window's own.
        The reasons it is an alarm (none: it is not)."""
        reasons = []
        if d.verdict == "unknown" and self.verdict != "unknown":
            reasons.append(f"verdict unknown: {d.reason}" if d.reason else "verdict unknown")
        faults = {**d.faults, "flow_gain_loss": d.flow_gain_loss}
        if confirmed is not None:
            for name, level in confirmed.items():
                before = self.levels.get(name, 0)
                if level > before:
                    fault = faults.get(name)
                    at = f" ({fault.magnitude_pct:.2f} % in this window)" if fault is not None else ""
                    reasons.append(f"{name} level {before} to {level} confirmed{at}")
                self.levels[name] = level
        elif d.named:
            for name, fault in faults.items():
                if fault is None or not fault.named:
                    continue
                before = self.levels.get(name, 0)
                if fault.level > before:
                    reasons.append(f"{name} level {before} to {fault.level} ({fault.magnitude_pct:.2f} %)")
                self.levels[name] = fault.level
        self.verdict = d.verdict
        return reasons

    def status(self, name: str, level: int, message: str = "") -> str:
        """The reason a status is an alarm ('' when it is not): its level became ERROR."""
        before = self.status_levels.get(name, 0)
        self.status_levels[name] = level
        if level == self.ERROR and before != self.ERROR:
            return f"{name} ERROR: {message}" if message else f"{name} ERROR"
        return ""


# ---- the files -------------------------------------------------------------------------------

class EvidenceJob(NamedTuple):
    path: str                      # where it goes (the writer adds -2, -3 ... if taken)
    span: EvidenceSpan
    messages: dict                 # topic -> [Kept], as kept (EvidenceRing.snapshot)
    before: dict                   # topic -> Kept: a latched topic's last message before the span
    metadata: dict                 # str -> str
    config: EvidenceConfig
    prefix: str                    # the actuator's files in the folder start with this
    latched: frozenset = frozenset()   # topics whose last message before the span goes in too
    packed: PackedBlocks | None = None  # the sensor blocks as the feature node gave them, checked
    block_topics: tuple = ()           # their topics, by stream index (unpacked on the writer's thread)


class EvidenceResult(NamedTuple):
    path: str                      # the file written, or the one that was not
    error: str                     # '' when written
    cpu_s: float = 0.0             # the writer thread's CPU time for it
    messages: int = 0
    size_bytes: int = 0


_SLUG = re.compile(r"[^A-Za-z0-9]+")


def file_prefix(actuator: str) -> str:
    """The start of an actuator's file names."""
    return (_SLUG.sub("_", actuator).strip("_") or "eha") + "_"


def file_name(actuator: str, wall_time_s: float, reason: str) -> str:
    """<actuator>_<UTC time of the alarm>_<what>.mcap"""
    stamp = datetime.fromtimestamp(wall_time_s, timezone.utc)
    what = _SLUG.sub("-", reason.split(":")[0].split("(")[0]).strip("-").lower()[:40] or "alarm"
    return f"{file_prefix(actuator)}{stamp:%Y%m%dT%H%M%S}.{stamp.microsecond // 1000:03d}Z_{what}.mcap"


def evidence_metadata(*, actuator: str, unit_serial: str, model_id: str, baseline: dict | None,
                      span: EvidenceSpan, config: EvidenceConfig, node: str = "",
                      baseline_time_ns: int | None = None) -> dict:
    """The files' metadata record: every value a string, as MCAP metadata is. baseline_time_ns:
    the ROS time of the baseline's last window (the windows up to it were diagnosed against the
    unit's tolerances)."""
    return {"format": EVIDENCE_FORMAT, "namespace": actuator, "unit_serial": unit_serial, "model_id": model_id,
            "commissioned": "true" if baseline is not None else "false",
            "baseline": json.dumps(baseline) if baseline is not None else "",
            "baseline_time_ns": str(baseline_time_ns) if baseline is not None and baseline_time_ns is not None else "",
            "reason": span.reasons, "alarms": json.dumps([{"t_ns": a.t_ns, "reason": a.reason} for a in span.alarms]),
            "on_demand": "true" if span.on_demand else "false", "start_ns": str(span.start_ns),
            "end_ns": str(span.end_ns), "pre_s": f"{config.pre_s:g}", "post_s": f"{config.post_s:g}", "node": node}


def ordered_messages(job: EvidenceJob):
    """(t_ns, topic, data) of a job's span in time order: each latched topic's last message before
    the span first (at its own time: the state the span starts in), then everything within it."""
    start, end = job.span.start_ns, job.span.end_ns
    messages = dict(job.messages)
    if job.packed is not None:
        messages.update(unpack_blocks(*job.packed[:4], job.block_topics))
    streams = []
    for topic, kept in messages.items():
        inside = sorted(((k.t_ns, topic, k.data) for k in kept if start <= k.t_ns <= end), key=lambda m: m[0])
        if topic in job.latched:
            earlier = [k for k in kept if k.t_ns < start]
            last = earlier[-1] if earlier else job.before.get(topic)
            if last is not None:
                inside.insert(0, (last.t_ns, topic, last.data))
        streams.append(inside)
    return heapq.merge(*streams, key=lambda m: m[0])


def write_mcap(path: str, job: EvidenceJob, schemas: dict, types: dict, yield_every: int = YIELD_EVERY) -> int:
    """Write a job's messages to path (through path + '.part'); the messages written.
    schemas: type name -> ros2msg definition; types: topic -> type name."""
    from mcap.writer import CompressionType, Writer

    part = path + ".part"
    count = 0
    try:
        with open(part, "wb") as f:
            writer = Writer(f, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
            writer.start(profile="ros2", library="ehafdi_monitor evidence")
            schema_ids, channel_ids = {}, {}
            for t_ns, topic, data in ordered_messages(job):
                channel = channel_ids.get(topic)
                if channel is None:
                    type_name = types[topic]
                    if type_name not in schema_ids:
                        schema_ids[type_name] = writer.register_schema(type_name, "ros2msg",
                                                                       schemas[type_name].encode())
                    channel = channel_ids[topic] = writer.register_channel(topic, "cdr", schema_ids[type_name])
                writer.add_message(channel, log_time=t_ns, data=data, publish_time=t_ns, sequence=count)
                count += 1
                if count % yield_every == 0:
                    time.sleep(0)        # the node's thread may want the interpreter: let it have it
            writer.add_metadata(EVIDENCE_METADATA, job.metadata)
            writer.finish()
        os.replace(part, path)
    except BaseException:
        try:
            os.unlink(part)
        except OSError:
            pass
        raise
    return count


def prune(directory: str, prefix: str, max_files: int, max_bytes: float) -> tuple[list[str], int, int]:
    """Remove an actuator's oldest files until at most max_files of them, of max_bytes together,
    remain; (removed, files left, bytes left)."""
    files = []
    for entry in os.scandir(directory):
        if entry.name.startswith(prefix) and entry.name.endswith(".mcap") and entry.is_file():
            stat = entry.stat()
            files.append((stat.st_mtime, entry.name, stat.st_size))
    files.sort()
    total = sum(size for _, _, size in files)
    removed = []
    while files and (len(files) > max_files or total > max_bytes):
        _, name, size = files.pop(0)
        os.unlink(os.path.join(directory, name))
        removed.append(name)
        total -= size
    return removed, len(files), total


@dataclass
class EvidenceState:
    """What /diagnostics says of the evidence (read by the node's thread, written by the writer's)."""

    written: int = 0
    failed: int = 0
    dropped: int = 0               # files not written because the writer was behind
    removed: int = 0               # old files removed to keep the folder within its bounds
    files: int = 0                 # the actuator's files in the folder after the last write
    bytes: int = 0
    last_path: str = ""
    last_error: str = ""
    problem: str = ""              # why the last file (or the folder) failed; '' once one is written
    cpu_s: float = 0.0             # the writer thread's CPU time, all files

    def values(self) -> dict:
        return {"evidence_written": self.written, "evidence_failed": self.failed,
                "evidence_dropped": self.dropped, "evidence_files": self.files,
                "evidence_mb": f"{self.bytes / 1e6:.2f}", "evidence_last_file": self.last_path or "none",
                "evidence_last_error": self.last_error or "none", "evidence_writer_cpu_s": f"{self.cpu_s:.3f}"}


class EvidenceWriter:
    """Writes evidence files on a thread of its own, from a bounded queue, and bounds the folder."""

    def __init__(self, schemas: dict, types: dict, queue_files: int = QUEUE_FILES):
        self.schemas, self.types = dict(schemas), dict(types)
        self.state = EvidenceState()
        self._lock = threading.Lock()
        self._queue: queue.Queue = queue.Queue(maxsize=queue_files)
        self._results: deque = deque(maxlen=64)
        self._thread = threading.Thread(target=self._run, name="evidence-writer", daemon=True)
        self._thread.start()

    def check_folder(self, directory: str) -> None:
        """Make the folder and try it, on the writer's thread; a failure shows as the problem."""
        try:
            self._queue.put_nowait(("check", directory))
        except queue.Full:
            pass

    def submit(self, job: EvidenceJob) -> bool:
        """Queue a file; False (counted as dropped) when the writer is too far behind to take it."""
        try:
            self._queue.put_nowait(("write", job))
            return True
        except queue.Full:
            with self._lock:
                self.state.dropped += 1
                self.state.last_error = f"{os.path.basename(job.path)}: not written, {QUEUE_FILES} files waiting"
            return False

    def results(self) -> list[EvidenceResult]:
        """The files written (or failed) since the last call."""
        out = []
        while self._results:
            out.append(self._results.popleft())
        return out

    def snapshot(self) -> EvidenceState:
        with self._lock:
            return EvidenceState(**self.state.__dict__)

    def wait(self, timeout_s: float = 10.0) -> bool:
        """Wait until every queued file is written (tests, shutdown)."""
        deadline = time.monotonic() + timeout_s
        while self._queue.unfinished_tasks and time.monotonic() < deadline:
            time.sleep(0.01)
        return not self._queue.unfinished_tasks

    def close(self, timeout_s: float = 10.0) -> None:
        self.wait(timeout_s)
        try:
            self._queue.put(("stop", None), timeout=1.0)
        except queue.Full:
            return
        self._thread.join(timeout=timeout_s)

    def _run(self) -> None:
        while True:
            kind, item = self._queue.get()
            try:
                if kind == "stop":
                    return
                if kind == "check":
                    self._check(item)
                else:
                    self._write(item)
            except Exception as error:  # noqa: BLE001 - the writer reports, it never dies
                with self._lock:
                    self.state.failed += 1
                    self.state.problem = self.state.last_error = f"{type(error).__name__}: {error}"
            finally:
                self._queue.task_done()

    def _check(self, directory: str) -> None:
        try:
            os.makedirs(directory, exist_ok=True)
            probe = os.path.join(directory, f".write-test-{os.getpid()}-{threading.get_ident()}")
            with open(probe, "wb") as f:
                f.write(b"x")
            os.unlink(probe)
        except OSError as error:
            with self._lock:
                self.state.problem = f"evidence folder {directory} not writable: {error.strerror or error}"

    def _write(self, job: EvidenceJob) -> None:
        started = time.thread_time()
        path = job.path
        try:
            directory = os.path.dirname(path) or "."
            os.makedirs(directory, exist_ok=True)
            stem, k = path[:-len(".mcap")], 2
            while os.path.exists(path):
                path, k = f"{stem}-{k}.mcap", k + 1
            count = write_mcap(path, job, self.schemas, self.types)
            size = os.path.getsize(path)
            removed, files, total = prune(directory, job.prefix, job.config.max_files, job.config.max_mb * 1e6)
            cpu = time.thread_time() - started
            error = "" if path not in {os.path.join(directory, r) for r in removed} else \
                f"{os.path.basename(path)}: {size / 1e6:.1f} MB, more than evidence_max_mb: removed"
            with self._lock:
                s = self.state
                s.written += 0 if error else 1
                s.failed += 1 if error else 0
                s.removed += len(removed)
                s.files, s.bytes, s.cpu_s = files, total, s.cpu_s + cpu
                s.last_path = "" if error else path
                s.last_error = error or s.last_error
                s.problem = error
            self._results.append(EvidenceResult(path, error, cpu, count, size))
        except OSError as error:
            why = f"{os.path.basename(path)} not written: {error.strerror or error}"
            with self._lock:
                s = self.state
                s.failed += 1
                s.cpu_s += time.thread_time() - started
                s.last_error = s.problem = why
            self._results.append(EvidenceResult(path, why, time.thread_time() - started))


__all__ = ["AlarmWatch", "EVIDENCE_METADATA", "EvidenceConfig", "EvidenceJob", "EvidenceRecorder", "EvidenceResult",
           "EvidenceRing", "EvidenceSpan", "EvidenceState", "EvidenceWriter", "PackedBlocks", "check_packed",
           "evidence_metadata", "file_name", "file_prefix", "full_definition", "ordered_messages", "pack_blocks", "prune", "unpack_blocks",
           "write_mcap"]
