"""Decoding CDR messages without ROS: a fast path for sensor_msgs/JointState, rosbags otherwise.

The analysis reads hundreds of thousands of JointStates; :func:`decode_joint_state` parses the
little-endian CDR layout directly (about 5x faster than a generic deserialiser). Any other type,
or big-endian data, goes through a ``rosbags`` typestore built from the bag's own schemas
(:class:`Decoder`), so bags with types this machine has never installed still decode.
"""
from __future__ import annotations

import struct
from collections.abc import Iterable
from typing import Any, NamedTuple

from tentacle_bag.errors import BagError
from tentacle_bag.msgdefs import split_definition

JOINT_STATE = "sensor_msgs/msg/JointState"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


class JointStateData(NamedTuple):
    """A decoded sensor_msgs/JointState (arrays as tuples of floats: cheaper than numpy for
    a few values, ``np.asarray`` them when needed)."""

    stamp_ns: int  #: header.stamp [ns]
    frame_id: str
    name: list[str]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def decode_joint_state(data: bytes | memoryview) -> JointStateData:
    """Parse a serialized sensor_msgs/JointState (CDR, little endian)."""
    buf = memoryview(data)
    if len(buf) < 4 or bytes(buf[:2]) != b"\x00\x01":
        raise BagError("JointState: not little-endian CDR (encapsulation "
                       f"{bytes(buf[:2]).hex() or 'missing'})")
    b = buf[4:]
    try:
        sec, nsec = _STAMP.unpack_from(b, 0)
        pos = 8
        n = _U32.unpack_from(b, pos)[0]
        pos += 4
        frame_id = bytes(b[pos:pos + n - 1]).decode() if n else ""
        pos += n
        pos = (pos + 3) & ~3
        count = _U32.unpack_from(b, pos)[0]
        pos += 4
        names = []
        for _ in range(count):
            pos = (pos + 3) & ~3
            n = _U32.unpack_from(b, pos)[0]
            pos += 4
            names.append(bytes(b[pos:pos + n - 1]).decode())
            pos += n
        arrays: list[tuple[float, ...]] = []
        for _ in range(3):
            pos = (pos + 3) & ~3
            count = _U32.unpack_from(b, pos)[0]
            pos += 4
            if count:
                pos = (pos + 7) & ~7
                arrays.append(struct.unpack_from(f"<{count}d", b, pos))
                pos += 8 * count
            else:
                arrays.append(())
    except (struct.error, UnicodeDecodeError) as exc:
        raise BagError(f"JointState: truncated or corrupt CDR data ({exc})") from exc
    return JointStateData(sec * 1_000_000_000 + nsec, frame_id, names, arrays[0], arrays[1],
                          arrays[2])


class Decoder:
    """Deserialises CDR messages of the types a bag's schemas define (rosbags typestore)."""

    def __init__(self, schemas: Iterable[tuple[str, str, bytes | str]] = ()) -> None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self._store = get_typestore(Stores.ROS2_JAZZY)
        known = set(self._store.fielddefs)
        types: dict[str, Any] = {}
        for name, encoding, data in schemas:
            if encoding != "ros2msg":
                continue
            text = data.decode() if isinstance(data, bytes | bytearray) else str(data)
            for tname, ttext in split_definition(text, name):
                if tname not in known and tname not in types:
                    types.update(get_types_from_msg(ttext, tname))
        if types:
            self._store.register(types)

    def decode(self, data: bytes | memoryview, type_name: str) -> Any:
        """A rosbags message object (fields as attributes, arrays as numpy)."""
        try:
            return self._store.deserialize_cdr(data, type_name)
        except KeyError as exc:
            raise BagError(f"no definition of {type_name!r} in the bag or the typestore") from exc

    def serialize(self, msg: Any, type_name: str) -> bytes:
        """CDR bytes of a rosbags message object (little endian)."""
        return bytes(self._store.serialize_cdr(msg, type_name))

    @property
    def types(self) -> Any:
        """The typestore's message classes: ``decoder.types['sensor_msgs/msg/JointState']``."""
        return self._store.types
