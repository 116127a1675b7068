"""Reading serialised SampleBlocks: what rclpy writes, what the simulator writes, what is broken."""

import array
import struct

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from ehafdi_common.sample_block_wire import WireError, parse_sample_block, serialized_sample_block
from ehafdi_msgs.msg import SampleBlock


def rclpy_block(frame_id: str, n: int, stamp_ns: int = 1_765_000_000_123_456_789, first: int = 12_345,
                period: float = 1e-4) -> tuple[bytes, np.ndarray]:
    values = np.random.default_rng(n).normal(0.0, 0.01, n)
    msg = SampleBlock(first_sample_index=first, sample_period_s=period)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.values_m = array.array("d", values.tobytes())
    return serialize_message(msg), values


@pytest.mark.parametrize("frame_id", ["", "j", "jack", "jack_lvdt", "a frame id of some length"])
@pytest.mark.parametrize("n", [1, 7, 500])
def test_what_rclpy_serialises_reads_back_field_by_field(frame_id, n):
    data, values = rclpy_block(frame_id, n)
    fields = parse_sample_block(data)
    assert (fields.stamp_ns, fields.first_sample_index, fields.sample_period_s) == (1_765_000_000_123_456_789,
                                                                                  12_345, 1e-4)
    np.testing.assert_array_equal(fields.values_m, values)


def test_what_the_simulator_publishes_reads_back():
    values = np.array([0.0, np.nan, -1e-3, 1e300])
    fields = parse_sample_block(serialized_sample_block(7_000_000_001, 3, 5e-6, values))
    assert (fields.stamp_ns, fields.first_sample_index, fields.sample_period_s) == (7_000_000_001, 3, 5e-6)
    np.testing.assert_array_equal(fields.values_m, values)


def test_big_endian_cdr_is_read_too():
    values = np.array([1.5, -2.25, 3e-5])
    head = struct.pack(">2s2siII4sQdI4x", b"\x00\x00", b"\x00\x00", 12, 34, 1, b"\x00" * 4, 99, 1e-4, values.size)
    fields = parse_sample_block(head + values.astype(">f8").tobytes())
    assert (fields.stamp_ns, fields.first_sample_index, fields.sample_period_s) == (12_000_000_034, 99, 1e-4)
    np.testing.assert_array_equal(fields.values_m, values)


@pytest.mark.parametrize("mangle,reason", [
    (lambda b: b[:10], "shorter"),
    (lambda b: b"\x00\x07" + b[2:], "encapsulation"),
    (lambda b: b[:12] + struct.pack("<I", 10_000) + b[16:], "frame_id"),
    (lambda b: b[:-8], "announced"),
])
def test_malformed_bytes_are_refused_with_the_reason(mangle, reason):
    data, _ = rclpy_block("jack", 5)
    with pytest.raises(WireError, match=reason):
        parse_sample_block(mangle(data))
