"""Export of joint paths as ROS 2 bags of ``sensor_msgs/msg/JointState`` (MCAP storage), written
with ``rosbags`` (extra ``ros``); readable by Foxglove, RViz (``ros2 bag play``) and MoveIt tools.

``export_bag(path, joint_names, q, period)`` writes a rosbag2 directory ``OUT`` holding
``OUT.mcap`` and ``metadata.yaml``, topic ``/joint_states``, stamps ``k · period`` seconds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from testbed.errors import TestbedError

TOPIC = "/joint_states"


def _typestore():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # optional extra "ros"
        raise TestbedError(f"export-bag needs the 'rosbags' package (pip install "
                           f"'ik-testbed[ros]'): {exc}") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def export_bag(out: str | Path, joint_names: list[str], path: NDArray[np.float64],
               period: float = 1e-3, frame_id: str = "") -> Path:
    """Write the finite rows of ``path`` (n, nq) as JointState messages; returns the bag folder.

    Positions in radians in ``joint_names`` order; velocity and effort empty. Bad arguments
    and a folder that cannot be written raise :class:`TestbedError`."""
    store = _typestore()
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    out = Path(out)
    folder = out.with_suffix("") if out.suffix == ".mcap" else out
    if folder.exists():
        raise TestbedError(f"{folder} exists; rosbag2 writes a new folder")
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise TestbedError(f"period: expected a finite number of seconds > 0, got {period!r}")
    rows = np.asarray(path, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(joint_names):
        raise TestbedError(f"path: expected shape (n, {len(joint_names)}), got {rows.shape}")
    try:
        return _write(folder, rows, joint_names, period, frame_id, store, Writer, StoragePlugin)
    except (OSError, WriterError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise TestbedError(f"{folder}: cannot write the bag ({reason})") from None


def _write(folder, rows, joint_names, period, frame_id, store, Writer, StoragePlugin) -> Path:
    """Write the bag (see :func:`export_bag`)."""
    msg_type = "sensor_msgs/msg/JointState"
    joint_state = store.types[msg_type]
    header_t = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    with Writer(folder, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(TOPIC, msg_type, typestore=store)
        for k, q in enumerate(rows):
            if not np.all(np.isfinite(q)):
                continue
            stamp_ns = round(k * period * 1e9)
            message = joint_state(
                header=header_t(stamp=time_t(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                                frame_id=frame_id),
                name=list(joint_names), position=q.copy(), velocity=np.zeros(0),
                effort=np.zeros(0))
            writer.write(connection, stamp_ns, store.serialize_cdr(message, msg_type))
    return folder


def read_bag(folder: str | Path) -> tuple[list[str], NDArray[np.float64], NDArray[np.int64]]:
    """(joint names, positions (n, nq), stamps ns) of a bag written by :func:`export_bag`."""
    from rosbags.highlevel import AnyReader

    store = _typestore()
    positions, stamps, names = [], [], []
    with AnyReader([Path(folder)], default_typestore=store) as reader:
        connections = [c for c in reader.connections if c.topic == TOPIC]
        for connection, timestamp, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            names = list(message.name)
            positions.append(np.asarray(message.position, dtype=float))
            stamps.append(timestamp)
    return names, np.array(positions), np.array(stamps, dtype=np.int64)
