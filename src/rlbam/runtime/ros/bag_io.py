"""ROS 1 and ROS 2 bags without ROS: the ``rosbags`` library with rlbam's hri_msgs definitions.

``rosbags`` (pure Python) reads ROS 1 ``.bag`` files and ROS 2 bags (a folder with
``metadata.yaml`` and ``.db3`` or ``.mcap`` files), and writes both. A ROS 1 bag carries its
message definitions; a ROS 2 bag may not, so the typestore (ROS 1 Noetic's or ROS 2 Humble's)
also holds ROS4HRI's ``hri_msgs/IdsList``, ``Gesture`` and ``Expression``, registered from the
``.msg`` text shipped in ``runtime/ros/msg`` (the definitions the ROS 1 node generates its classes
from); a ROS 1 bag is read with the definitions it carries. Only rosbags' public API is used.

:class:`FrameGraph` is the TF lookup a bag needs: the newest transform of each child frame
(as ``tf2``'s lookup at time 0 gives), composed along the tree with scipy's rotations.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlbam.runtime.ros.hri_msgs import NAMES, definition

ROS2_SUFFIXES = (".db3", ".mcap")


def typestore(ros2: bool, hri: bool = True):
    """rosbags' typestore of the bag's ROS generation, with hri_msgs registered from our .msg text
    (``hri``). A ROS 1 bag is read with ``hri=False``: it carries its own definitions, and rosbags
    would compare their ROS 1 MD5 sums with ours, which its parser computes differently for
    hri_msgs' quoted string constants."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    if not hri:
        return store
    types: dict[str, Any] = {}
    for name in NAMES:
        types.update(get_types_from_msg(definition(name), f"hri_msgs/msg/{name}"))
    if "tf2_msgs/msg/TFMessage" not in store.types:  # not in rosbags' ROS 1 store: /tf's one-line type
        types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    store.register(types)
    return store


def bag_kind(path: Path) -> str:
    """``ros1`` for a .bag file, ``ros2`` for a ROS 2 bag folder (or a .db3/.mcap file inside one)."""
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise ValueError(f"{path} is a folder without metadata.yaml: not a ROS 2 bag")
        return "ros2"
    if path.suffix in ROS2_SUFFIXES:
        return "ros2"
    if path.suffix == ".bag":
        return "ros1"
    raise ValueError(f"{path}: not a bag (a ROS 1 .bag file, or a ROS 2 bag folder or its .db3/.mcap file)")


def _reader_path(path: Path) -> Path:
    """A ROS 2 bag's storage file given alone: its folder (rosbags reads the folder's metadata)."""
    if path.is_file() and path.suffix in ROS2_SUFFIXES:
        if (path.parent / "metadata.yaml").is_file():
            return path.parent
        raise ValueError(f"{path}: a ROS 2 storage file without the metadata.yaml of its bag folder beside it; "
                         f"give the bag folder (ros2 bag record writes both)")
    return path


@dataclass(frozen=True)
class BagMessage:
    topic: str
    t: float  # bag time, seconds
    msg: Any  # rosbags' deserialised message (attributes as the .msg fields)


def messages(path: str | Path) -> Iterator[BagMessage]:
    """Every message of a ROS 1 or ROS 2 bag in time order, deserialised."""
    path = Path(path)
    if bag_kind(path) == "ros2":
        from rosbags.highlevel import AnyReader

        with AnyReader([_reader_path(path)], default_typestore=typestore(True)) as reader:
            for connection, stamp, raw in reader.messages():
                yield BagMessage(connection.topic, stamp * 1e-9, reader.deserialize(raw, connection.msgtype))
        return
    # ROS 1: the types from the definitions the bag carries. Not AnyReader, which checks each
    # definition's MD5 sum as rosbags computes it, and that differs from ROS 1's (and genpy's) for
    # messages with quoted string constants, as hri_msgs/Expression has.
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import get_types_from_msg

    store = typestore(False, hri=False)
    with Reader(path) as reader:
        types: dict[str, Any] = {}
        for connection in reader.connections:
            if connection.msgtype not in store.types:
                msgdef: Any = connection.msgdef  # a MessageDefinition (its text in .data), a str in older rosbags
                types.update(get_types_from_msg(getattr(msgdef, "data", msgdef), connection.msgtype))
        store.register({k: v for k, v in types.items() if k not in store.types})
        for connection, stamp, raw in reader.messages():
            yield BagMessage(connection.topic, stamp * 1e-9, store.deserialize_ros1(raw, connection.msgtype))


class FrameGraph:
    """TF frames from /tf and /tf_static: the newest transform per child, looked up through the tree."""

    def __init__(self) -> None:
        self.parent: dict[str, tuple[str, tuple[float, float, float], tuple[float, float, float, float]]] = {}

    def set(self, transform: Any) -> None:
        """A ``geometry_msgs/TransformStamped``."""
        tr, q = transform.transform.translation, transform.transform.rotation
        child = transform.child_frame_id.lstrip("/")
        self.parent[child] = (transform.header.frame_id.lstrip("/"), (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))

    def _to_root(self, frame: str):
        """(root, rotation, translation) of ``frame`` in its tree's root (None on a loop)."""
        from scipy.spatial.transform import Rotation

        rot, trans = Rotation.identity(), (0.0, 0.0, 0.0)
        seen = {frame}
        while frame in self.parent:
            parent, t, q = self.parent[frame]
            r = Rotation.from_quat(q)
            # p_parent = r * p_frame + t, applied after what we have so far
            trans = tuple(r.apply(trans) + t)
            rot = r * rot
            frame = parent
            if frame in seen:
                return None
            seen.add(frame)
        return frame, rot, trans

    def lookup(self, base: str, frame: str) -> tuple[tuple[float, float, float], tuple[float, float, float, float]] | None:
        """``frame``'s pose in ``base`` (translation, quaternion x y z w), or None when not connected."""
        a, b = self._to_root(frame), self._to_root(base)
        if a is None or b is None or a[0] != b[0]:
            return None
        inv = b[1].inv()
        trans = inv.apply([a[2][i] - b[2][i] for i in range(3)])
        q = (inv * a[1]).as_quat()
        return (float(trans[0]), float(trans[1]), float(trans[2])), (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
