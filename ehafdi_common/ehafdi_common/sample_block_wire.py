"""ehafdi_msgs/SampleBlock on the wire: serialised straight from numpy for Publisher.publish(bytes),
and read straight into numpy from a raw subscription.

The simulator publishes 300 blocks a second. Converting each message from Python to C and
serialising it cost about 30 us more than these few bytes of packing (docs/disturbances.md §5);
on the feature node's side, rclpy's conversion of a received block to a Python message costs
about 16 us, reading its fields here about 1 us. The layout is the CDR (XCDR1) that
rmw_fastrtps writes for SampleBlock.msg, little-endian as below (big-endian is read too):

    encapsulation 00 01 00 00
    header.stamp.sec int32, header.stamp.nanosec uint32, header.frame_id: uint32 length 1 + NUL
    pad to 8; first_sample_index uint64; sample_period_s float64
    values_m: uint32 count, pad to 8, count float64

Alignment counts from the end of the 4-byte encapsulation. tests/node/test_simulator_node.py
checks the packing against rclpy.serialization, byte for byte outside the padding (which rclpy
leaves uninitialised) and deserialised field by field; tests/unit/common/test_sample_block_wire.py
reads what rclpy serialises, any frame_id, both byte orders, and refuses what is malformed.
"""

from __future__ import annotations

import struct
import sys
from typing import NamedTuple

import numpy as np

_HEAD = struct.Struct("<4siII4sQdI4x")   # encapsulation .. count, with the frame_id and padding
_ENCAPSULATION = b"\x00\x01\x00\x00"
_EMPTY_FRAME_ID = b"\x00\x00\x00\x00"   # its NUL terminator, then 3 bytes of padding to 8

if sys.byteorder != "little":  # pragma: no cover - the layout above is little-endian CDR
    raise ImportError("sample_block_wire packs little-endian CDR on a little-endian machine only")


def serialized_sample_block(stamp_ns: int, first_sample_index: int, sample_period_s: float,
                            values_m: np.ndarray) -> bytes:
    """The serialised SampleBlock of these fields (frame_id empty)."""
    values = np.ascontiguousarray(values_m, dtype="<f8")
    sec, nanosec = divmod(int(stamp_ns), 10**9)
    return _HEAD.pack(_ENCAPSULATION, sec, nanosec, 1, _EMPTY_FRAME_ID, int(first_sample_index),
                      float(sample_period_s), values.size) + values.tobytes()


class WireError(ValueError):
    """Bytes that are not a serialised SampleBlock; str(error) says why."""


class SampleBlockFields(NamedTuple):
    """In the order StreamAligner.push takes them."""

    first_sample_index: int
    sample_period_s: float
    stamp_ns: int
    values_m: np.ndarray          # float64, a read-only view of the received bytes


_BYTE_ORDERS = {b"\x00\x01": "<", b"\x00\x00": ">"}    # CDR_LE, CDR_BE


def parse_sample_block(data) -> SampleBlockFields:
    """The fields of a serialised SampleBlock (what a raw subscription delivers)."""
    data = memoryview(data).cast("B")
    if len(data) < 24:
        raise WireError(f"{len(data)} bytes: shorter than any SampleBlock")
    order = _BYTE_ORDERS.get(bytes(data[:2]))
    if order is None:
        raise WireError(f"encapsulation {bytes(data[:4]).hex()}: not plain CDR")
    sec, nanosec, id_length = struct.unpack_from(order + "iII", data, 4)
    offset = 16 + id_length                     # past frame_id and its NUL
    offset += -(offset - 4) % 8                 # first_sample_index is 8-aligned
    if offset + 20 > len(data):
        raise WireError(f"frame_id of {id_length} bytes runs past the {len(data)} bytes")
    first, period, count = struct.unpack_from(order + "QdI", data, offset)
    offset += 20
    offset += -(offset - 4) % 8
    if offset + 8 * count > len(data):
        raise WireError(f"{count} samples announced, {max(len(data) - offset, 0) // 8} present")
    values = np.frombuffer(data, dtype=order + "f8", count=count, offset=offset)
    return SampleBlockFields(first, period, sec * 1_000_000_000 + nanosec,
                             values if order == "<" else values.astype(float))

