"""A scan as a ROS 1 bag and an MCAP file (rosbags), for RViz and Foxglove.

Topics (each camera ``depthK`` of the scan):

| topic | type | content |
|---|---|---|
| ``/camera/depthK/depth/image_raw`` | ``sensor_msgs/Image`` | ``16UC1``, millimetres, 0 = no data |
| ``/camera/depthK/color/image_raw`` | ``sensor_msgs/Image`` | ``rgb8`` |
| ``/camera/depthK/camera_info`` | ``sensor_msgs/CameraInfo`` | pinhole, no distortion |
| ``/tf`` | ``tf2_msgs/TFMessage`` | ``row`` -> ``depthK_optical`` (the frame's pose) |
| ``/scan/cloud`` | ``sensor_msgs/PointCloud2`` | the fused cloud in ``row``, x y z float32 |

Frame k is stamped ``start_time + k`` seconds. The message building and file writing reuse
:mod:`vinespray.report.bag` (read-only).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vinespray.errors import VinesprayError
from vinespray.report.bag import _Messages, _ns, _rosbags, _temporary

ROW_FRAME = "row"
CLOUD_TOPIC = "/scan/cloud"


def _topics(cameras: list[str]) -> dict[str, str]:
    types = {"/tf": "tf2_msgs/msg/TFMessage", CLOUD_TOPIC: "sensor_msgs/msg/PointCloud2"}
    for cam in cameras:
        types[f"/camera/{cam}/depth/image_raw"] = "sensor_msgs/msg/Image"
        types[f"/camera/{cam}/color/image_raw"] = "sensor_msgs/msg/Image"
        types[f"/camera/{cam}/camera_info"] = "sensor_msgs/msg/CameraInfo"
    return types


def _image(m: _Messages, header: Any, image: NDArray[Any], encoding: str) -> Any:
    data = np.ascontiguousarray(image)
    if encoding == "16UC1":
        data = data.astype("<u2")
    return m.make(
        "sensor_msgs/msg/Image",
        header=header,
        height=int(image.shape[0]),
        width=int(image.shape[1]),
        encoding=encoding,
        is_bigendian=0,
        step=int(data.strides[0]),
        data=np.frombuffer(data.tobytes(), dtype=np.uint8),
    )


def _camera_info(m: _Messages, header: Any, intr: dict[str, Any]) -> Any:
    names = [f[0] for f in m.ts.fielddefs["sensor_msgs/msg/CameraInfo"][1]]
    upper = "K" in names  # ROS 1 spells the matrices D, K, R, P; ROS 2 d, k, r, p
    fx, fy, cx, cy = intr["fx"], intr["fy"], intr["cx"], intr["cy"]
    mats = {
        "d": np.zeros(5),
        "k": np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=float),
        "r": np.eye(3).ravel(),
        "p": np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0], dtype=float),
    }
    return m.make(
        "sensor_msgs/msg/CameraInfo",
        header=header,
        height=int(intr["height"]),
        width=int(intr["width"]),
        distortion_model="plumb_bob",
        **{(k.upper() if upper else k): v for k, v in mats.items()},
    )


def _tf(m: _Messages, header: Any, child: str, pose: NDArray[np.float64]) -> Any:
    qx, qy, qz, qw = Rotation.from_matrix(pose[:3, :3]).as_quat()
    tr = m.make(
        "geometry_msgs/msg/Transform",
        translation=m.make("geometry_msgs/msg/Vector3", x=pose[0, 3], y=pose[1, 3], z=pose[2, 3]),
        rotation=m.make("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw),
    )
    stamped = m.make(
        "geometry_msgs/msg/TransformStamped", header=header, child_frame_id=child, transform=tr
    )
    return m.make("tf2_msgs/msg/TFMessage", transforms=[stamped])


def _cloud(m: _Messages, header: Any, points: NDArray[np.float64]) -> Any:
    pts = np.ascontiguousarray(points, dtype="<f4")
    fields = [
        m.make("sensor_msgs/msg/PointField", name=n, offset=4 * i, datatype=7, count=1)
        for i, n in enumerate("xyz")
    ]  # datatype 7: FLOAT32
    return m.make(
        "sensor_msgs/msg/PointCloud2",
        header=header,
        height=1,
        width=int(pts.shape[0]),
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=12 * int(pts.shape[0]),
        data=np.frombuffer(pts.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def scan_messages(
    frames: list[Any],
    cloud: NDArray[np.float64],
    intrinsics: dict[str, Any],
    m: _Messages,
    *,
    start_time: float = 0.0,
) -> list[tuple[str, float, Any]]:
    """Every (topic, time [s], message) of a scan, in time order."""
    out: list[tuple[str, float, Any]] = []
    t_end = start_time
    for f in frames:
        t = start_time + float(f.index)
        t_end = max(t_end, t)
        optical = f"{f.camera}_optical"
        head = m.header(t, optical)
        depth_mm = np.clip(np.round(f.depth * 1000.0), 0, 65535).astype(np.uint16)
        out.append(("/tf", t, _tf(m, m.header(t, ROW_FRAME), optical, f.row_from_camera)))
        out.append((f"/camera/{f.camera}/camera_info", t, _camera_info(m, head, intrinsics)))
        out.append((f"/camera/{f.camera}/depth/image_raw", t, _image(m, head, depth_mm, "16UC1")))
        out.append((f"/camera/{f.camera}/color/image_raw", t, _image(m, head, f.color, "rgb8")))
    out.append((CLOUD_TOPIC, t_end, _cloud(m, m.header(t_end, ROW_FRAME), cloud)))
    return out


def _with_tf(typestore: Any) -> Any:
    """``typestore`` with ``tf2_msgs/msg/TFMessage`` (rosbags' ROS 1 store lacks it)."""
    if "tf2_msgs/msg/TFMessage" not in typestore.fielddefs:
        from rosbags.typesys import get_types_from_msg

        typestore.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return typestore


def write_scan_bags(
    frames: list[Any],
    cloud: NDArray[np.float64],
    intrinsics: dict[str, Any],
    out_dir: str | os.PathLike[str],
    *,
    start_time: float = 0.0,
) -> list[Path]:
    """Write ``out_dir/scan.bag`` (ROS 1) and ``out_dir/scan.mcap`` (ROS 2 Humble, CDR)."""
    rb = _rosbags()
    out = Path(out_dir)
    cameras = sorted({f.camera for f in frames})
    types = _topics(cameras)
    paths = []
    # ROS 1 bag
    m1 = _Messages(_with_tf(rb.typesys.get_typestore(rb.typesys.Stores.ROS1_NOETIC)))
    target = out / "scan.bag"
    with _temporary(target) as tmp:
        with rb.rosbag1.Writer(tmp) as writer:
            conns = {t: writer.add_connection(t, k, typestore=m1.ts) for t, k in types.items()}
            for topic, t, msg in scan_messages(
                frames, cloud, intrinsics, m1, start_time=start_time
            ):
                writer.write(conns[topic], _ns(t), m1.ts.serialize_ros1(msg, types[topic]))
        os.replace(tmp, target)
    paths.append(target)
    # MCAP
    m2 = _Messages(_with_tf(rb.typesys.get_typestore(rb.typesys.Stores.ROS2_HUMBLE)))
    target = out / "scan.mcap"
    with _temporary(target) as tmp:
        storage = rb.rosbag2.StoragePlugin.MCAP
        with rb.rosbag2.Writer(tmp, version=9, storage_plugin=storage) as writer:
            conns = {t: writer.add_connection(t, k, typestore=m2.ts) for t, k in types.items()}
            for topic, t, msg in scan_messages(
                frames, cloud, intrinsics, m2, start_time=start_time
            ):
                writer.write(conns[topic], _ns(t), bytes(m2.ts.serialize_cdr(msg, types[topic])))
        files = list(tmp.glob("*.mcap"))
        if len(files) != 1:
            raise VinesprayError(f"{target}: the MCAP writer made {len(files)} files, expected 1")
        os.replace(files[0], target)
    paths.append(target)
    return paths


__all__ = ["CLOUD_TOPIC", "ROW_FRAME", "scan_messages", "write_scan_bags"]
