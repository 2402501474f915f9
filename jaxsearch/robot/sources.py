"""Camera sources for sessions: ``read() -> (rgb uint8 [H, W, 3], depth f32 [H, W] m with NaN
unknown, intrinsics f32[4] (fx, fy, cx, cy) px)``.

* :class:`StereoSource`: two OpenCV ``VideoCapture`` devices (or one side-by-side device),
  rectified and matched by :class:`jaxsearch.robot.stereo.StereoRectifier`.
* :class:`RGBDSource`: colour images plus 16-bit depth images (two sorted file lists), depth
  scale in metres per unit.

A read that fails (a disconnected device, a dropped frame) is retried ``retries`` times and
then raises :class:`CameraError` naming the device; a frame of the wrong size or a corrupt file
raises it at once.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from jaxsearch.errors import CameraError
from jaxsearch.robot.stereo import StereoCalibration, StereoRectifier


def _open(device) -> cv2.VideoCapture:
    cap = cv2.VideoCapture(device)
    if not cap.isOpened():
        raise CameraError(f"camera {device!r} cannot be opened (disconnected or wrong index/path)")
    return cap


class StereoSource:
    """A calibrated stereo camera: ``left`` and ``right`` devices (index, path or URL), or one
    ``side_by_side`` device whose frames hold the left image beside the right."""

    def __init__(
        self,
        calibration: StereoCalibration,
        left=None,
        right=None,
        side_by_side=None,
        max_disparity: int = 128,
        retries: int = 3,
        retry_wait_s: float = 0.05,
    ):
        if (side_by_side is None) == (left is None or right is None):
            raise ValueError("give either left and right devices or one side_by_side device")
        self.rectifier = StereoRectifier(calibration)
        self.max_disparity, self.retries, self.retry_wait_s = max_disparity, retries, retry_wait_s
        self.devices = [side_by_side] if side_by_side is not None else [left, right]
        self.caps = [_open(d) for d in self.devices]

    def _grab(self, i: int) -> np.ndarray:
        for _ in range(self.retries + 1):
            ok, img = self.caps[i].read()
            if ok and img is not None and img.size:
                return img
            time.sleep(self.retry_wait_s)
        raise CameraError(
            f"camera {self.devices[i]!r} gave no frame after {self.retries + 1} tries "
            "(disconnected, or the stream ended)"
        )

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w, h = self.rectifier.calib.image_size
        if len(self.caps) == 1:
            both = self._grab(0)
            if both.shape[:2] != (h, 2 * w):
                raise CameraError(
                    f"side-by-side frame is {both.shape[1]} x {both.shape[0]} px; the calibration "
                    f"needs {2 * w} x {h}"
                )
            left, right = both[:, :w], both[:, w:]
        else:
            left, right = self._grab(0), self._grab(1)
        for name, img in (("left", left), ("right", right)):
            if img.shape[:2] != (h, w):
                raise CameraError(
                    f"{name} frame is {img.shape[1]} x {img.shape[0]} px; the calibration is for "
                    f"{w} x {h}"
                )
        left = cv2.cvtColor(left, cv2.COLOR_BGR2RGB)
        right = cv2.cvtColor(right, cv2.COLOR_BGR2RGB)
        rgb, depth = self.rectifier.depth(left, right, self.max_disparity)
        return rgb, depth, self.rectifier.intrinsics

    def close(self) -> None:
        for cap in self.caps:
            cap.release()


class RGBDSource:
    """Colour and 16-bit depth image files, read in order (sorted names)."""

    def __init__(
        self,
        color_files: list[str | Path],
        depth_files: list[str | Path],
        intrinsics,
        depth_scale_m: float = 0.001,
    ):
        if len(color_files) != len(depth_files):
            raise ValueError(
                f"{len(color_files)} colour files but {len(depth_files)} depth files; expected "
                "one depth image per colour image"
            )
        if not depth_scale_m > 0:
            raise ValueError(f"depth_scale_m = {depth_scale_m} must be > 0")
        self.pairs = list(zip(map(Path, color_files), map(Path, depth_files), strict=True))
        self.intrinsics = np.asarray(intrinsics, np.float32).reshape(4)
        self.depth_scale_m = float(depth_scale_m)
        self.index = 0

    @staticmethod
    def from_folder(folder, intrinsics, depth_scale_m: float = 0.001) -> RGBDSource:
        """``*_depth.png`` files as depth, the other PNGs as colour (same order)."""
        folder = Path(folder)
        depth = sorted(folder.glob("*_depth.png"))
        color = sorted(p for p in folder.glob("*.png") if not p.name.endswith("_depth.png"))
        return RGBDSource(color, depth, intrinsics, depth_scale_m)

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.index >= len(self.pairs):
            raise CameraError(f"RGB-D source exhausted after {len(self.pairs)} frames")
        color_path, depth_path = self.pairs[self.index]
        self.index += 1
        color = cv2.imread(str(color_path), cv2.IMREAD_COLOR)
        depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        if color is None:
            raise CameraError(f"colour image {color_path} is missing or corrupt")
        if depth is None:
            raise CameraError(f"depth image {depth_path} is missing or corrupt")
        if depth.dtype != np.uint16 or depth.ndim != 2:
            raise CameraError(
                f"depth image {depth_path} is {depth.dtype}; expected 16-bit, 1 channel"
            )
        if depth.shape != color.shape[:2]:
            raise CameraError(
                f"depth {depth_path} is {depth.shape[::-1]} px but colour {color_path} is "
                f"{color.shape[1::-1]}"
            )
        metres = depth.astype(np.float32) * self.depth_scale_m
        metres[depth == 0] = np.nan
        return cv2.cvtColor(color, cv2.COLOR_BGR2RGB), metres, self.intrinsics
