"""ROS messages to and from arrays: images, camera info, poses and the belief as a point cloud.

Plain NumPy over the message objects that ``rosbags`` deserializes (ROS 1 and ROS 2 field
names both), so that bags, MCAP files and the ROS bridge share one conversion.  Frames:

* ROS's camera optical frame is x right, y down, z forward; jaxsearch's camera frame
  (:mod:`jaxsearch.frame`) is x right, y up, z forward, so ``cam_axes`` rows are the optical
  frame's x, -y and z axes in the world.
* ROS's pixel centres sit at integer coordinates (``K``'s cx, cy), jaxsearch's at + 0.5
  (pixel u looks along (u + 0.5 - cx) / fx): cx_jaxsearch = cx_ros + 0.5.

Depth: ``16UC1`` / ``mono16`` in millimetres (times ``depth_scale_m``), ``32FC1`` in metres;
0 and non-finite values are unknown (NaN).
"""

from __future__ import annotations

import cv2
import numpy as np

from jaxsearch.errors import CameraError

COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")


def field(msg, *names):
    """The first of ``names`` that the message has (ROS 1 and ROS 2 spell some fields apart)."""
    for name in names:
        if hasattr(msg, name):
            return getattr(msg, name)
    raise CameraError(f"{type(msg).__name__} has none of the fields {', '.join(names)}")


def stamp_ns(msg) -> int:
    """A message's ``header.stamp`` in integer nanoseconds."""
    stamp = msg.header.stamp
    sec = field(stamp, "sec", "secs")
    nsec = field(stamp, "nanosec", "nsecs")
    return int(sec) * 1_000_000_000 + int(nsec)


def _raw_pixels(msg, channels: int, dtype, topic: str) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dtype).itemsize
    data = np.asarray(msg.data, np.uint8)
    if step < w * channels * item or data.size < h * step:
        raise CameraError(
            f"{topic}: image of {w} x {h} px, step {step} holds {data.size} bytes; expected "
            f"{h} rows of at least {w * channels * item} bytes"
        )
    rows = data[: h * step].reshape(h, step)[:, : w * channels * item]
    big = bool(getattr(msg, "is_bigendian", 0))
    px = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(">" if big else "<"))
    return px.reshape(h, w, channels).astype(dtype)


def color_image(msg, topic: str = "colour") -> np.ndarray:
    """uint8 RGB [H, W, 3] of a ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8) or a
    ``sensor_msgs/CompressedImage`` (jpeg, png); CameraError naming any other encoding."""
    if hasattr(msg, "format"):  # CompressedImage
        img = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None or "compresseddepth" in msg.format.lower():
            raise CameraError(f"{topic}: compressed image {msg.format!r} is not a colour jpeg/png")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = msg.encoding
    if enc not in COLOR_ENCODINGS:
        raise CameraError(
            f"{topic}: colour encoding {enc!r} is not supported; allowed "
            f"{', '.join(COLOR_ENCODINGS)} or a compressed jpeg/png"
        )
    channels = {"mono8": 1, "rgb8": 3, "bgr8": 3}.get(enc, 4)
    px = _raw_pixels(msg, channels, np.uint8, topic)
    if enc == "mono8":
        return np.repeat(px, 3, axis=2)
    rgb = px[..., :3]
    return rgb[..., ::-1].copy() if enc.startswith("bgr") else rgb.copy()


def _compressed_depth(msg, topic: str, depth_scale_m: float) -> np.ndarray:
    """image_transport's ``compressedDepth``: a 12-byte header (format, quantization a, b) and
    a PNG of 16-bit values: millimetres for 16UC1, quantized inverse depth a / (v - b) for
    32FC1."""
    fmt = msg.format.lower()
    data = np.asarray(msg.data, np.uint8)
    png = cv2.imdecode(data[12:], cv2.IMREAD_UNCHANGED) if data.size > 12 else None
    if png is None or png.dtype != np.uint16:
        raise CameraError(f"{topic}: compressedDepth data is not a 16-bit PNG after its header")
    if fmt.startswith("16uc1") or fmt.startswith("mono16"):
        return (png.astype(np.float64) * depth_scale_m).astype(np.float32)
    if fmt.startswith("32fc1"):
        a, b = np.frombuffer(data[4:12].tobytes(), "<f4")
        v = png.astype(np.float64)
        with np.errstate(divide="ignore"):
            return np.where(v > 0, a / (v - b), np.nan).astype(np.float32)
    raise CameraError(f"{topic}: compressedDepth format {msg.format!r}; allowed 16UC1 or 32FC1")


def depth_image(msg, topic: str = "depth", depth_scale_m: float = 0.001) -> np.ndarray:
    """f32 [H, W] metres, NaN unknown, of a depth ``sensor_msgs/Image`` (16UC1 / mono16 times
    ``depth_scale_m``, 32FC1 in m) or a ``compressedDepth`` image; CameraError otherwise."""
    if hasattr(msg, "format"):
        if "compresseddepth" not in msg.format.lower():
            raise CameraError(
                f"{topic}: compressed depth {msg.format!r}; allowed image_transport's "
                "compressedDepth (16UC1 png or 32FC1)"
            )
        metres = _compressed_depth(msg, topic, depth_scale_m)
    elif msg.encoding in ("16UC1", "mono16"):
        mm = _raw_pixels(msg, 1, np.uint16, topic)[..., 0]
        metres = (mm.astype(np.float64) * depth_scale_m).astype(np.float32)
    elif msg.encoding == "32FC1":
        metres = _raw_pixels(msg, 1, np.float32, topic)[..., 0].astype(np.float32)
    else:
        raise CameraError(
            f"{topic}: depth encoding {msg.encoding!r} is not supported; allowed "
            f"{', '.join(DEPTH_ENCODINGS)} or compressedDepth"
        )
    return np.where(np.isfinite(metres) & (metres > 0), metres, np.nan).astype(np.float32)


def intrinsics(info, topic: str = "camera_info") -> tuple[np.ndarray, tuple[int, int]]:
    """(f64[4] jaxsearch intrinsics (fx, fy, cx, cy) px, (width, height)) of a
    ``sensor_msgs/CameraInfo``."""
    k = np.asarray(field(info, "k", "K"), np.float64).reshape(-1)
    if k.size != 9 or not k[0] > 0 or not k[4] > 0:
        raise CameraError(f"{topic}: CameraInfo K = {k.tolist()}; expected fx, fy > 0")
    return np.array([k[0], k[4], k[2] + 0.5, k[5] + 0.5]), (int(info.width), int(info.height))


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a 3 x 3 rotation matrix (columns are the
    rotated frame's axes), in float64."""
    r = np.asarray(r, np.float64)
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[i], q[j], q[k] = s / 4, (r[j, i] + r[i, j]) / s, (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    q = np.asarray(q)
    q = q / np.linalg.norm(q)
    return -q if q[3] < 0 else q


def matrix_from_quat(q) -> np.ndarray:
    """3 x 3 rotation matrix (float64) of a quaternion (x, y, z, w), normalized first."""
    x, y, z, w = np.asarray(q, np.float64) / np.linalg.norm(np.asarray(q, np.float64))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def optical_rotation(cam_axes) -> np.ndarray:
    """World-from-optical rotation (columns: the optical frame's x, y, z) of jaxsearch's
    ``cam_axes`` (rows right, up, forward)."""
    right, up, forward = np.asarray(cam_axes, np.float64)
    return np.stack([right, -up, forward], axis=1)


def cam_axes_from_rotation(r) -> np.ndarray:
    """jaxsearch's ``cam_axes`` (rows right, up, forward) of a world-from-optical rotation."""
    r = np.asarray(r, np.float64)
    return np.stack([r[:, 0], -r[:, 1], r[:, 2]])


def transform_of(translation, rotation) -> np.ndarray:
    """4 x 4 homogeneous transform (float64) from a ``Vector3``-like translation and a
    ``Quaternion``-like rotation (objects with x, y, z (, w))."""
    t = np.eye(4)
    t[:3, :3] = matrix_from_quat([rotation.x, rotation.y, rotation.z, rotation.w])
    t[:3, 3] = [translation.x, translation.y, translation.z]
    return t
