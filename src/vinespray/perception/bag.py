"""A scan as a ROS 1 bag and an MCAP file (rosbags), for RViz and Foxglove.

Topics (each camera ``depthK`` of the scan):

| topic | type | content |
|---|---|---|
| ``/camera/depthK/depth/image_raw`` | ``sensor_msgs/Image`` | ``16UC1``, millimetres, 0 = no data |
| ``/camera/depthK/color/image_raw`` | ``sensor_msgs/Image`` | ``rgb8`` |
| ``/camera/depthK/camera_info`` | ``sensor_msgs/CameraInfo`` | pinhole, no distortion |
| ``/tf`` | ``tf2_msgs/TFMessage`` | ``row`` -> ``depthK_optical`` (the frame's pose) |
| ``/scan/cloud`` | ``sensor_msgs/PointCloud2`` | the fused cloud in ``row``, x y z float32 |

Frame k is stamped ``start_time + k`` seconds. Written by :func:`vinespray.bagfile.write_bag`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vinespray.bagfile import Messages, Store, write_bag

if TYPE_CHECKING:
    from vinespray.perception.scan import Frame

ROW_FRAME = "row"
CLOUD_TOPIC = "/scan/cloud"


def _topics(cameras: list[str]) -> dict[str, str]:
    types = {"/tf": "tf2_msgs/msg/TFMessage", CLOUD_TOPIC: "sensor_msgs/msg/PointCloud2"}
    for cam in cameras:
        types[f"/camera/{cam}/depth/image_raw"] = "sensor_msgs/msg/Image"
        types[f"/camera/{cam}/color/image_raw"] = "sensor_msgs/msg/Image"
        types[f"/camera/{cam}/camera_info"] = "sensor_msgs/msg/CameraInfo"
    return types


def _image(m: Messages, header: Any, image: NDArray[Any], encoding: str) -> Any:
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


def _camera_info(m: Messages, header: Any, intr: dict[str, Any]) -> Any:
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


def _tf(m: Messages, header: Any, child: str, pose: NDArray[np.float64]) -> Any:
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


def _cloud(m: Messages, header: Any, points: NDArray[np.float64]) -> Any:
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
    frames: list[Frame],
    cloud: NDArray[np.float64],
    intrinsics: dict[str, Any],
    m: Messages,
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
        out.append(("/tf", t, _tf(m, m.header(t, ROW_FRAME), optical, f.row_from_camera)))
        out.append((f"/camera/{f.camera}/camera_info", t, _camera_info(m, head, intrinsics)))
        out.append((f"/camera/{f.camera}/depth/image_raw", t, _image(m, head, f.depth_mm, "16UC1")))
        out.append((f"/camera/{f.camera}/color/image_raw", t, _image(m, head, f.color, "rgb8")))
    out.append((CLOUD_TOPIC, t_end, _cloud(m, m.header(t_end, ROW_FRAME), cloud)))
    return out


_TF_MESSAGE = {  # rosbags' ROS 1 type store lacks it
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms"
}


def write_scan_bags(
    frames: list[Frame],
    cloud: NDArray[np.float64],
    intrinsics: dict[str, Any],
    out_dir: str | os.PathLike[str],
    *,
    start_time: float = 0.0,
) -> list[Path]:
    """Write ``out_dir/scan.bag`` (ROS 1) and ``out_dir/scan.mcap`` (ROS 2 Humble, CDR)."""
    out = Path(out_dir)
    types = _topics(sorted({f.camera for f in frames}))
    files: tuple[tuple[str, Store], ...] = (("scan.bag", "ros1"), ("scan.mcap", "ros2"))
    return [
        write_bag(
            out / name,
            store=store,
            types=types,
            messages=lambda m: scan_messages(frames, cloud, intrinsics, m, start_time=start_time),
            compression="none",
            extra_types=_TF_MESSAGE,
        )
        for name, store in files
    ]


__all__ = ["CLOUD_TOPIC", "ROW_FRAME", "scan_messages", "write_scan_bags"]
