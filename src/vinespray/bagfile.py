"""Writing ROS 1 bags and MCAP files (ROS 2 Humble definitions, CDR) with the rosbags library.

The one writer behind a run's bags (:mod:`vinespray.report.bag`) and a scan's
(:mod:`vinespray.perception.bag`): each gives its topics' types and a function that yields its
``(topic, t [s], message)`` in time order, built with :class:`Messages`. No ROS installation is
needed and rospy is never imported. Files are written under a temporary name and renamed, so
none is ever left half-written.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import numpy as np

from vinespray.errors import VinesprayError

Compression = Literal["lz4", "bz2", "none"]
Store = Literal["ros1", "ros2"]  # ROS 1 Noetic bag, or MCAP with ROS 2 Humble definitions
#: ``(topic, time [s], message)`` of one message to write
Stamped = tuple[str, float, Any]

_DTYPES = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def rosbags() -> Any:
    """The rosbags package, or a one-line error saying how to install it."""
    try:
        import rosbags.rosbag1
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError as exc:
        raise VinesprayError(
            f"writing bags needs the rosbags library ({exc}): pip install 'rosbags>=0.11,<0.12'"
        ) from None
    return rosbags


def stamp_ns(t: float) -> int:
    """Time ``t`` [s] as whole nanoseconds (never negative)."""
    return max(round(t * 1e9), 0)


class Messages:
    """Builds messages of one rosbags type store; fields not given take their zero value.

    The zero values are made once per type and shared between messages (nothing here changes a
    message after making it)."""

    def __init__(self, typestore: Any) -> None:
        self.ts = typestore
        self._defaults: dict[str, dict[str, Any]] = {}

    def make(self, msgtype: str, **given: Any) -> Any:
        """A ``msgtype`` message (e.g. ``"std_msgs/msg/Bool"``) with the ``given`` fields."""
        defaults = self._defaults.get(msgtype)
        if defaults is None:
            fields = self.ts.fielddefs[msgtype][1]
            defaults = self._defaults[msgtype] = {name: self._zero(kind) for name, kind in fields}
        return self.ts.types[msgtype](**{**defaults, **given})

    def _zero(self, kind: tuple[int, Any]) -> Any:
        node, spec = kind
        if node == 1:  # BASE: (type, string bound)
            base = spec[0]
            if base == "string":
                return ""
            return False if base == "bool" else _DTYPES[base](0).item()
        if node == 2:  # NAME: a nested message
            return self.make(spec)
        sub, count = spec  # ARRAY (3) of fixed length, SEQUENCE (4) of any length
        if sub[0] == 1 and sub[1][0] in _DTYPES:
            return np.zeros(count if node == 3 else 0, dtype=_DTYPES[sub[1][0]])
        return [self._zero(sub) for _ in range(count)] if node == 3 else []

    def header(self, t: float, frame_id: str = "") -> Any:
        sec, nanosec = divmod(stamp_ns(t), 1_000_000_000)
        stamp = self.make("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)
        return self.make("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def point(self, x: float, y: float, z: float) -> Any:
        return self.make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z))

    def pose(self, x: float, y: float, z: float) -> Any:
        unit = self.make("geometry_msgs/msg/Quaternion", w=1.0)
        return self.make("geometry_msgs/msg/Pose", position=self.point(x, y, z), orientation=unit)

    def vector(self, x: float) -> Any:
        return self.make("geometry_msgs/msg/Vector3", x=float(x))


def _messages(store: Store, extra_types: dict[str, str]) -> Messages:
    """A :class:`Messages` of ROS 1 Noetic's or ROS 2 Humble's type store, with ``extra_types``
    (message name -> definition) registered where the store lacks them."""
    rb = rosbags()
    stores = rb.typesys.Stores
    which = stores.ROS1_NOETIC if store == "ros1" else stores.ROS2_HUMBLE
    typestore = rb.typesys.get_typestore(which)
    for name, definition in extra_types.items():
        if name not in typestore.fielddefs:
            typestore.register(rb.typesys.get_types_from_msg(definition, name))
    return Messages(typestore)


@contextmanager
def _temporary(target: Path) -> Iterator[Path]:
    """A fresh temporary name beside ``target`` (removed afterwards, whatever it became)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        yield folder / target.name
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def write_bag(
    path: str | os.PathLike[str],
    *,
    store: Store,
    types: dict[str, str],
    messages: Callable[[Messages], Iterable[Stamped]],
    compression: Compression = "bz2",
    extra_types: dict[str, str] | None = None,
    on_message: Callable[[float], None] | None = None,
) -> Path:
    """Write ``messages(m)`` on the topics of ``types`` (topic -> message type) to ``path``:
    a ROS 1 bag (``store="ros1"``, chunks compressed with ``compression``) or one MCAP file
    (``"ros2"``, zstd chunks unless ``compression`` is "none"), atomically. ``on_message(t)`` is
    called after each message written. Returns the path."""
    rb = rosbags()
    m = _messages(store, extra_types or {})
    target = Path(path)
    with _temporary(target) as tmp:
        if store == "ros1":
            writer = rb.rosbag1.Writer(tmp)
            if compression != "none":
                writer.set_compression(writer.CompressionFormat[compression.upper()])
            serialize = m.ts.serialize_ros1
        else:
            writer = rb.rosbag2.Writer(tmp, version=9, storage_plugin=rb.rosbag2.StoragePlugin.MCAP)
            if compression != "none":  # MCAP's own chunk compression
                enums = rb.rosbag2.enums
                writer.set_compression(enums.CompressionMode.STORAGE, enums.CompressionFormat.ZSTD)
            serialize = m.ts.serialize_cdr
        with writer:
            conns = {t: writer.add_connection(t, kind, typestore=m.ts) for t, kind in types.items()}
            for topic, t, msg in messages(m):
                writer.write(conns[topic], stamp_ns(t), bytes(serialize(msg, types[topic])))
                if on_message is not None:
                    on_message(t)
        made = [tmp] if store == "ros1" else list(tmp.glob("*.mcap"))  # rosbag2 writes a folder
        if len(made) != 1:
            raise VinesprayError(f"{target}: the MCAP writer made {len(made)} files, expected 1")
        os.replace(made[0], target)
    return target


__all__ = ["Compression", "Messages", "Stamped", "Store", "rosbags", "stamp_ns", "write_bag"]
