"""Evidence of the alarms (core.health.evidence): which diagnoses and statuses are alarms, the span
of each file and the merging of close alarms, the ring of kept messages, the message definitions
as rosbag2 writes them, and the writer: MCAP that the mcap reader and mcap_ros2 decode message by
message, a folder kept within its bounds oldest first, a disk that refuses is reported, not raised."""
import errno
import os
import time

import numpy as np
import pytest

from ehafdi_common.sample_block_wire import serialized_sample_block
from ehafdi_monitor.core.diagnosis.diagnoser import Diagnosis
from ehafdi_monitor.core.diagnosis.levels import FaultEstimate
from ehafdi_monitor.core.health import evidence
from ehafdi_monitor.core.health.evidence import (
    EVIDENCE_METADATA,
    AlarmWatch,
    EvidenceConfig,
    EvidenceJob,
    EvidenceRecorder,
    EvidenceRing,
    EvidenceWriter,
    evidence_metadata,
    file_name,
    file_prefix,
    full_definition,
    pack_blocks,
    unpack_blocks,
)
from helpers.paths import read_only_folder
from helpers.recordings import decoded_messages, definitions, encode, metadata

S = 1_000_000_000
NS = "/eha"
TYPES = {f"{NS}/jack_position": "ehafdi_msgs/msg/SampleBlock", f"{NS}/health": "ehafdi_msgs/msg/Health",
         f"{NS}/supply_pressure": "sensor_msgs/msg/FluidPressure", "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
LATCHED = frozenset({f"{NS}/health", f"{NS}/supply_pressure"})


def _fault(pct, named=True):
    import dataclasses
    return dataclasses.replace(FaultEstimate.from_estimate(pct, 0.05, -1, float("nan"), True), named=named)


def diagnosis(clogging, gain_loss, verdict="diagnosed", reason=""):
    return Diagnosis(verdict, reason, _fault(clogging), _fault(gain_loss))


# ---- alarms ------------------------------------------------------------------------------------

def test_a_level_that_rises_is_an_alarm_and_one_that_holds_or_falls_is_not():
    watch = AlarmWatch()
    assert watch.diagnosis(diagnosis(2, 2)) == []
    assert watch.diagnosis(diagnosis(7, 2)) == ["clogging level 0 to 1 (7.00 %)"]
    assert watch.diagnosis(diagnosis(7.5, 2)) == []
    assert watch.diagnosis(diagnosis(3, 2)) == []                      # it fell: no alarm
    assert watch.diagnosis(diagnosis(12, 16)) == ["clogging level 0 to 2 (12.00 %)", "gain_loss level 0 to 3 (16.00 %)"]
    unknown = Diagnosis("unknown", "residual 9 above the threshold 2", _fault(12), _fault(16))
    assert watch.diagnosis(unknown) == ["verdict unknown: residual 9 above the threshold 2"]
    assert watch.diagnosis(unknown) == []                              # it stays unknown: one alarm
    assert watch.diagnosis(diagnosis(12, 16)) == []                    # the levels named before it
    between = Diagnosis("diagnosed", "", _fault(18, named=False), _fault(16))
    assert watch.diagnosis(between) == []                              # a level not named is no rise


def test_with_confirmed_levels_only_a_confirmed_rise_is_an_alarm():
    watch = AlarmWatch()
    assert watch.diagnosis(diagnosis(12, 2), {"clogging": 0, "gain_loss": 0}) == []     # not yet confirmed
    assert watch.diagnosis(diagnosis(12, 2), {"clogging": 2, "gain_loss": 0}) == [
        "clogging level 0 to 2 confirmed (12.00 % in this window)"]
    assert watch.diagnosis(diagnosis(9, 2), {"clogging": 2, "gain_loss": 0}) == []      # the window's own dip
    assert watch.diagnosis(diagnosis(12, 2), {"clogging": 2, "gain_loss": 0}) == []     # nor its rise again


def test_a_status_that_turns_error_is_an_alarm_once():
    watch = AlarmWatch()
    assert watch.status("eha: EHA health", 1, "clogging level 2") == ""
    assert watch.status("eha: EHA health", 2, "clogging level 3") == "eha: EHA health ERROR: clogging level 3"
    assert watch.status("eha: EHA health", 2, "clogging level 3") == ""
    assert watch.status("eha: EHA prognosis", 2, "") == "eha: EHA prognosis ERROR"
    assert watch.status("eha: EHA health", 0) == "" and watch.status("eha: EHA health", 2) != ""


# ---- the span of each file ---------------------------------------------------------------------

def test_a_file_spans_pre_s_before_its_alarm_to_post_s_after_and_close_alarms_share_it():
    recorder = EvidenceRecorder(pre_s=10, post_s=2)
    assert recorder.alarm(100 * S, "a") is None
    assert recorder.hold_from_ns == 90 * S
    assert recorder.due(101 * S) is None
    assert recorder.alarm(int(101.5 * S), "b") is None                 # within post_s: the same file, longer
    assert recorder.due(int(103.4 * S)) is None
    span = recorder.due(int(103.5 * S))
    assert (span.start_ns, span.end_ns, span.reasons) == (90 * S, int(103.5 * S), "a; b")
    assert recorder.pending is None and recorder.merged == 1
    recorder.alarm(200 * S, "c")
    assert recorder.due(202 * S).reasons == "c"
    recorder.alarm(300 * S, "d")
    done = recorder.alarm(int(302.5 * S), "e")                        # after post_s: the first is done
    assert done is None or done.reasons == "d"
    assert recorder.pending.reasons == "e" and recorder.pending.start_ns == int(292.5 * S)


def test_alarms_that_never_stop_make_files_of_a_bounded_span():
    recorder = EvidenceRecorder(pre_s=10, post_s=2, max_extra_span_s=30)
    spans = []
    for k in range(200):                                              # an alarm every second for 200 s
        span = recorder.alarm(k * S, f"alarm {k}")
        spans += [span] if span is not None else []
    assert len(spans) >= 5
    assert all(s.end_ns - s.start_ns <= 42 * S for s in spans)
    assert spans[1].alarms[0].t_ns == spans[0].end_ns                 # the next file begins where one stopped


def test_a_file_on_demand_is_the_last_pre_s_and_leaves_the_alarm_being_collected():
    recorder = EvidenceRecorder(pre_s=5, post_s=2)
    recorder.alarm(50 * S, "a")
    now = recorder.now(51 * S, "on demand")
    assert (now.start_ns, now.end_ns, now.on_demand) == (46 * S, 51 * S, True)
    assert recorder.pending.reasons == "a" and recorder.flush().reasons == "a" and recorder.pending is None


# ---- the ring ----------------------------------------------------------------------------------

def test_the_ring_keeps_its_span_the_last_latched_message_and_what_a_file_needs():
    ring = EvidenceRing(keep_s=3, latched={"/h"})
    for k in range(10):
        ring.add("/b", k * S, b"b%d" % k)
    ring.add("/h", 0, b"h0")
    assert [m.t_ns for m in ring.topics["/b"]] == [6 * S, 7 * S, 8 * S, 9 * S]
    ring.add("/h", 9 * S, b"h9")
    assert ring.before["/h"].data == b"h0" and "/b" not in ring.before
    ring.hold_from_ns = 7 * S
    for k in range(10, 14):
        ring.add("/b", k * S, b"b")
    assert ring.topics["/b"][0].t_ns == 7 * S                        # held for the file being collected
    assert ring.bytes == sum(len(m.data) for q in ring.topics.values() for m in q)
    small = EvidenceRing(keep_s=100, max_bytes=10)
    for k in range(10):
        small.add("/b", k, b"xxxx")
    assert small.bytes <= 10 and small.dropped == 8
    # a message too large for any working node set is not kept, and the ring keeps what it had
    capped = EvidenceRing(keep_s=100, max_message_bytes=8)
    capped.add("/b", 1, b"small")
    capped.add("/b", 2, b"x" * 9)
    assert [m.data for m in capped.topics["/b"]] == [b"small"] and capped.dropped == 1 and capped.bytes == 5


# ---- message definitions -----------------------------------------------------------------------


def test_a_span_of_blocks_packs_and_unpacks_to_what_was_kept_and_says_what_it_lacks():
    topics = ("commanded_position", "jack_position", "spool_position")
    ring = EvidenceRing(5.0)
    for k in range(100):                                 # 10 s of 0.1 s blocks; the ring keeps the last 5 s
        for i, topic in enumerate(topics):
            ring.add(topic, k * 100_000_000, bytes([i, k]) * (k + 1))
    packed = pack_blocks(ring, topics, 6_000_000_000, 8_000_000_000, 100_000_000)
    assert packed.message == ""
    blocks = unpack_blocks(packed.streams, packed.stamps_ns, packed.sizes, packed.data, topics)
    for i, topic in enumerate(topics):
        assert [b.t_ns for b in blocks[topic]] == [k * 100_000_000 for k in range(60, 81)]
        assert [b.data for b in blocks[topic]] == [bytes([i, k]) * (k + 1) for k in range(60, 81)]
    late = pack_blocks(ring, topics, 2_000_000_000, 8_000_000_000, 100_000_000)   # starts before the ring
    assert "jack_position from 2.9 s into the span" in late.message and "evidence_keep_s" in late.message
    assert len(late.sizes) == 3 * 32                     # what it has: 4.9 s to 8 s
    with pytest.raises(ValueError, match="not one span of blocks"):
        unpack_blocks(packed.streams, packed.stamps_ns, packed.sizes, packed.data[:-1], topics)
    with pytest.raises(ValueError, match="stream 2 of 2 topics"):
        unpack_blocks(packed.streams, packed.stamps_ns, packed.sizes, packed.data, topics[:2])


def test_definitions_are_concatenated_as_rosbag2_does():
    texts = {("p", "Top"): "# top\nint32 a\nInner inner\nq/Other[] others\nstring s\n",
             ("p", "Inner"): "q/Other x\nuint8 K = 3\n", ("q", "Other"): "float64 v\n"}
    text = full_definition("p/msg/Top", lambda package, name: texts[(package, name)])
    line = "=" * 80
    assert text == ("# top\nint32 a\nInner inner\nq/Other[] others\nstring s\n"
                    f"\n{line}\nMSG: p/Inner\nq/Other x\nuint8 K = 3\n"
                    f"\n{line}\nMSG: q/Other\nfloat64 v\n")                # each type once, depth first, sorted


def test_the_node_sets_definitions_parse_with_mcap_ros2():
    from mcap_ros2._dynamic import generate_dynamic

    for name, text in definitions(*TYPES.values(), "ehafdi_msgs/msg/StepFeatures", "ehafdi_msgs/msg/Prognosis").items():
        assert name in generate_dynamic(name, text)
        assert text.count("MSG: std_msgs/Header") <= 1


# ---- the writer --------------------------------------------------------------------------------

def health(t_ns, level):
    return encode("ehafdi_msgs/msg/Health", {"header": {"stamp": {"sec": t_ns // S, "nanosec": t_ns % S}},
                                              "verdict": 0, "clogging": {"level": level}, "model_id": "m"})


def job_of(tmp_path, span, ring, name="eha_test.mcap", config=None):
    config = config or EvidenceConfig(directory=str(tmp_path))
    messages, before = ring.snapshot()
    md = evidence_metadata(actuator="eha", unit_serial="SN1", model_id="m", baseline={"serial": "SN1"}, span=span,
                           config=config, node="/eha/monitor_node", baseline_time_ns=5 * S)
    return EvidenceJob(os.path.join(config.directory, name), span, messages, before, md, config, file_prefix("eha"),
                       ring.latched)


def filled_ring(seconds=20, start=0):
    """10 ms blocks of the jack, a health each 0.5 s, a pressure reading at the start, diagnostics each second."""
    ring = EvidenceRing(keep_s=100, latched=LATCHED)
    ring.add(f"{NS}/supply_pressure", start * S, encode("sensor_msgs/msg/FluidPressure",
                                                       {"fluid_pressure": 21e6, "variance": 0.0}))
    for k in range(int(seconds * 100)):
        t = start * S + k * 10_000_000
        ring.add(f"{NS}/jack_position", t, serialized_sample_block(t, k * 100, 1e-4, np.full(100, k * 1e-6)))
        if k % 50 == 0:
            ring.add(f"{NS}/health", t, health(t, k // 500))
        if k % 100 == 0:
            ring.add("/diagnostics", t, encode("diagnostic_msgs/msg/DiagnosticArray", {"status": [
                {"level": 0, "name": "eha: EHA health", "message": "healthy", "hardware_id": "eha",
                 "values": [{"key": "k", "value": "v"}]}]}))
    return ring


@pytest.fixture
def writer():
    w = EvidenceWriter(definitions(*TYPES.values()), TYPES)
    yield w
    w.close()


def test_a_file_opens_every_message_decodes_and_it_holds_its_span(tmp_path, writer):
    ring = filled_ring()
    span = EvidenceRecorder(pre_s=10, post_s=2).now(16 * S)
    span.start_ns, span.end_ns = 4 * S, 16 * S
    assert writer.submit(job_of(tmp_path, span, ring))
    assert writer.wait()
    (result,) = writer.results()
    assert result.error == "" and result.path == str(tmp_path / "eha_test.mcap") and result.cpu_s > 0
    messages = decoded_messages(result.path)
    topics = [topic for topic, _, _ in messages]
    assert topics.count(f"{NS}/jack_position") == 1201                 # 4 s to 16 s of 10 ms blocks, both ends
    assert topics[0] == f"{NS}/supply_pressure"                        # the latched reading from before the span
    first_block = next(m for topic, _, m in messages if topic == f"{NS}/jack_position")
    assert first_block.first_sample_index == 400 * 100 and len(first_block.values_m) == 100
    healths = [m for topic, _, m in messages if topic == f"{NS}/health"]
    assert [h.clogging.level for h in healths][:4] == [0, 0, 0, 1]    # the one just before the span, then those in it
    assert all(t >= 4 * S for topic, t, _ in messages if topic not in LATCHED)
    assert sorted(t for _, t, _ in messages) == [t for _, t, _ in messages]
    md = metadata(result.path)[EVIDENCE_METADATA]
    assert (md["unit_serial"], md["namespace"], md["model_id"], md["baseline_time_ns"]) == ("SN1", "eha", "m",
                                                                                            str(5 * S))
    assert md["baseline"] == '{"serial": "SN1"}' and md["reason"] == "on demand"
    state = writer.snapshot()
    assert state.written == 1 and state.files == 1 and state.last_path == result.path and state.problem == ""
    assert not list(tmp_path.glob("*.part"))


def test_the_folder_keeps_its_bounds_oldest_first(tmp_path, writer):
    ring = filled_ring(seconds=3)
    config = EvidenceConfig(directory=str(tmp_path), max_files=3, max_mb=1000)
    (tmp_path / "other_actuator.mcap").write_bytes(b"not ours")
    paths = []
    for k in range(5):
        span = EvidenceRecorder(2, 0).now(3 * S)
        name = file_name("eha", 1_800_000_000 + k, f"clogging level {k} to {k + 1}")
        assert writer.submit(job_of(tmp_path, span, ring, name, config))
        assert writer.wait()
        paths.append(tmp_path / name)
        os.utime(paths[-1], (time.time() - 100 + k, time.time() - 100 + k))
    left = sorted(p.name for p in tmp_path.glob("eha_*.mcap"))
    assert left == sorted(p.name for p in paths[-3:]) and (tmp_path / "other_actuator.mcap").exists()
    assert paths[0].name.startswith("eha_20270115T080000.000Z_clogging-level-0-to-1")
    size = paths[-1].stat().st_size
    tight = EvidenceConfig(directory=str(tmp_path), max_files=100, max_mb=2.5 * size / 1e6)
    assert writer.submit(job_of(tmp_path, EvidenceRecorder(2, 0).now(3 * S), ring, "eha_last.mcap", tight))
    assert writer.wait()
    assert len(list(tmp_path.glob("eha_*.mcap"))) == 2 and (tmp_path / "eha_last.mcap").exists()
    assert writer.snapshot().removed == 4 and writer.snapshot().files == 2


def test_a_folder_that_cannot_be_written_is_a_problem_not_an_exception(tmp_path, writer, monkeypatch):
    ring = filled_ring(seconds=2)
    with read_only_folder(tmp_path / "ro") as folder:
        writer.check_folder(str(folder))
        assert writer.wait()
        assert "not writable" in writer.snapshot().problem
        config = EvidenceConfig(directory=str(folder))
        assert writer.submit(job_of(tmp_path, EvidenceRecorder(1, 0).now(2 * S), ring, config=config))
        assert writer.wait()
        (result,) = writer.results()
        assert "not written" in result.error and writer.snapshot().failed == 1
        assert not os.listdir(folder)

    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(evidence, "write_mcap", full)
    assert writer.submit(job_of(tmp_path, EvidenceRecorder(1, 0).now(2 * S), ring))
    assert writer.wait()
    assert "No space left on device" in writer.snapshot().problem
    monkeypatch.undo()
    assert writer.submit(job_of(tmp_path, EvidenceRecorder(1, 0).now(2 * S), ring))
    assert writer.wait()
    assert writer.snapshot().problem == ""                         # one written again: the problem is over


def test_a_writer_that_is_behind_drops_files_and_never_waits(tmp_path, monkeypatch):
    gate = __import__("threading").Event()
    monkeypatch.setattr(evidence, "write_mcap", lambda *args, **kwargs: gate.wait(10) and 0)
    writer = EvidenceWriter(definitions(*TYPES.values()), TYPES, queue_files=2)
    try:
        ring = filled_ring(seconds=1)
        started = time.perf_counter()
        accepted = [writer.submit(job_of(tmp_path, EvidenceRecorder(1, 0).now(S), ring, f"eha_{k}.mcap"))
                    for k in range(6)]
        assert time.perf_counter() - started < 0.5
        assert accepted.count(False) >= 3 and writer.snapshot().dropped == accepted.count(False)
    finally:
        gate.set()
        writer.close()
