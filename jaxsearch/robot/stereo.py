"""Stereo depth for the real robot: calibration file, rectification, SGBM disparity, depth.

The paper's robot placed salient regions in 3D with a Bumblebee stereo camera.  Here a
calibrated pair (:class:`StereoCalibration`, from a JSON or YAML file) is rectified with
``cv2.stereoRectify`` maps, matched with ``cv2.StereoSGBM`` (:func:`disparity`), and turned into
z-depth ``Z = f B / (d + doffs)`` (:func:`depth_from_disparity`), with NaN wherever the
disparity is invalid.  Units: pixels for disparity and intrinsics, metres for depth and
baseline.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np


class CalibrationError(ValueError):
    """A calibration file or value that cannot be used; the message names the field."""


def _gray(img: np.ndarray, name: str) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim == 3 and img.shape[2] == 3:
        if img.dtype != np.uint8:
            if not np.issubdtype(img.dtype, np.floating) or not np.all(np.isfinite(img)):
                raise ValueError(f"{name}: expected uint8 or finite float RGB, got {img.dtype}")
            img = np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if img.ndim == 2 and img.dtype == np.uint8:
        return img
    raise ValueError(f"{name} has shape {img.shape} and dtype {img.dtype}; expected (H, W, 3)")


def disparity(
    left_rgb: np.ndarray,
    right_rgb: np.ndarray,
    max_disparity: int = 128,
    block_size: int = 5,
    min_disparity: int = 0,
) -> np.ndarray:
    """Disparity f32[H, W] (px, left image) of a rectified pair by semi-global block matching.

    ``left_rgb``/``right_rgb``: uint8 [H, W, 3] (or float in [0, 1], or uint8 grey [H, W]) of
    the same shape.  Disparities are searched in [min_disparity, max_disparity); SGBM needs a
    multiple of 16 for the range, so it is rounded up and results above ``max_disparity`` are
    dropped.  Pixels without a confident match (SGBM's uniqueness and speckle filters, the
    left-right check, the left border where no match exists) are NaN.
    """
    if not isinstance(max_disparity, (int, np.integer)) or not 1 <= max_disparity <= 1024:
        raise ValueError(f"max_disparity = {max_disparity!r} must be an int in [1, 1024]")
    if not isinstance(block_size, (int, np.integer)) or block_size < 1 or block_size % 2 == 0:
        raise ValueError(f"block_size = {block_size!r} must be an odd int >= 1")
    left, right = _gray(left_rgb, "left_rgb"), _gray(right_rgb, "right_rgb")
    if left.shape != right.shape:
        raise ValueError(f"left ({left.shape}) and right ({right.shape}) sizes differ")
    span = -(-(max_disparity - min_disparity) // 16) * 16
    sgbm = cv2.StereoSGBM_create(
        minDisparity=min_disparity,
        numDisparities=span,
        blockSize=block_size,
        P1=8 * block_size**2,
        P2=32 * block_size**2,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    raw = sgbm.compute(left, right).astype(np.float32) / 16.0  # fixed point, 4 fractional bits
    valid = (raw >= min_disparity) & (raw <= max_disparity) & (raw > 0)
    return np.where(valid, raw, np.nan).astype(np.float32)


def depth_from_disparity(
    disp: np.ndarray, focal_px: float, baseline_m: float, doffs_px: float = 0.0
) -> np.ndarray:
    """z-depth f32[H, W] (m) = focal_px * baseline_m / (disp + doffs_px); NaN where the disparity
    is NaN or the sum is not positive.  ``doffs_px`` is the difference of the two cameras'
    principal points along x (zero after ``cv2.stereoRectify`` with CALIB_ZERO_DISPARITY)."""
    if not focal_px > 0 or not baseline_m > 0:
        raise ValueError(f"focal_px = {focal_px} and baseline_m = {baseline_m} must be > 0")
    d = np.asarray(disp, np.float32) + np.float32(doffs_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.float32(focal_px * baseline_m) / d
    return np.where(np.isfinite(d) & (d > 0), z, np.nan).astype(np.float32)


def _matrix(raw, name: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"calibration field {name!r} is not numeric: {raw!r}") from exc
    if arr.size != int(np.prod(shape)):
        raise CalibrationError(
            f"calibration field {name!r} has {arr.size} values; expected {int(np.prod(shape))} "
            f"(shape {shape})"
        )
    arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(f"calibration field {name!r} has non-finite values")
    return arr


@dataclasses.dataclass(frozen=True)
class StereoCalibration:
    """A calibrated stereo pair (OpenCV conventions; the right camera relative to the left).

    Attributes:
        image_size: (width, height) px of each image.
        k_left, k_right: f64[3, 3] camera matrices (px).
        dist_left, dist_right: f64[5] distortion (k1, k2, p1, p2, k3).
        rotation: f64[3, 3] and translation: f64[3] (m), x_right = R x_left + T.
        rectified: the images are already rectified (no remapping; ``doffs_px`` applies).
        doffs_px: principal-point x difference of a rectified pair (Middlebury's doffs).
    """

    image_size: tuple[int, int]
    k_left: np.ndarray
    k_right: np.ndarray
    dist_left: np.ndarray
    dist_right: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    rectified: bool = False
    doffs_px: float = 0.0

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.translation))

    @staticmethod
    def from_dict(raw: dict) -> StereoCalibration:
        """From a dict with the attributes' names (``baseline_m`` may replace ``translation``
        for a pair displaced along x; distortion defaults to zero); checked field by field."""
        if not isinstance(raw, dict):
            raise CalibrationError(f"calibration must be a mapping, got {type(raw).__name__}")
        missing = [k for k in ("image_size", "k_left") if k not in raw]
        if missing:
            raise CalibrationError(f"calibration lacks field(s) {missing}")
        size = _matrix(raw["image_size"], "image_size", (2,))
        if np.any(size < 16) or np.any(size != np.round(size)):
            raise CalibrationError(f"image_size = {size.tolist()} must be two ints >= 16")
        k_left = _matrix(raw["k_left"], "k_left", (3, 3))
        k_right = _matrix(raw.get("k_right", k_left), "k_right", (3, 3))
        for name, k in (("k_left", k_left), ("k_right", k_right)):
            if not (k[0, 0] > 0 and k[1, 1] > 0 and k[2, 2] == 1.0):
                raise CalibrationError(f"{name} needs fx, fy > 0 and k[2][2] = 1, got {k.tolist()}")
        zeros = np.zeros(5)
        if "translation" in raw:
            t = _matrix(raw["translation"], "translation", (3,))
        elif "baseline_m" in raw:
            t = np.array([-float(raw["baseline_m"]), 0.0, 0.0])
        else:
            raise CalibrationError("calibration needs 'translation' (m) or 'baseline_m'")
        if not 1e-3 <= np.linalg.norm(t) <= 10.0:
            raise CalibrationError(
                f"baseline |translation| = {np.linalg.norm(t)} m not in [1e-3, 10]"
            )
        rot = _matrix(raw.get("rotation", np.eye(3)), "rotation", (3, 3))
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-4):
            raise CalibrationError("calibration field 'rotation' is not a rotation matrix")
        return StereoCalibration(
            image_size=(int(size[0]), int(size[1])),
            k_left=k_left,
            k_right=k_right,
            dist_left=_matrix(raw.get("dist_left", zeros), "dist_left", (5,)),
            dist_right=_matrix(raw.get("dist_right", zeros), "dist_right", (5,)),
            rotation=rot,
            translation=t,
            rectified=bool(raw.get("rectified", False)),
            doffs_px=float(raw.get("doffs_px", 0.0)),
        )

    @staticmethod
    def load(path: str | Path) -> StereoCalibration:
        """From a JSON file, or a YAML / XML file in OpenCV's FileStorage format."""
        path = Path(path)
        if not path.is_file():
            raise CalibrationError(f"calibration file {path} does not exist")
        if path.suffix.lower() == ".json":
            try:
                raw = json.loads(path.read_text())
            except json.JSONDecodeError as exc:
                raise CalibrationError(f"calibration file {path} is not valid JSON: {exc}") from exc
            return StereoCalibration.from_dict(raw)
        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as exc:  # OpenCV's parser raises either
            raise CalibrationError(f"calibration file {path} cannot be parsed: {exc}") from exc
        if not fs.isOpened():
            raise CalibrationError(f"calibration file {path} cannot be opened by cv2.FileStorage")
        raw = {}
        for key in fs.root().keys():
            node = fs.getNode(key)
            if node.isString():
                raw[key] = node.string()
            elif node.isReal() or node.isInt():
                raw[key] = node.real()
            elif node.isSeq():
                raw[key] = [node.at(i).real() for i in range(node.size())]
            elif node.mat() is not None:
                raw[key] = node.mat()
        fs.release()
        if isinstance(raw.get("rectified"), str):
            raw["rectified"] = raw["rectified"].lower() in ("1", "true", "yes")
        return StereoCalibration.from_dict(raw)

    def to_dict(self) -> dict:
        return {
            "image_size": list(self.image_size),
            "k_left": self.k_left.tolist(),
            "k_right": self.k_right.tolist(),
            "dist_left": self.dist_left.tolist(),
            "dist_right": self.dist_right.tolist(),
            "rotation": self.rotation.tolist(),
            "translation": self.translation.tolist(),
            "rectified": self.rectified,
            "doffs_px": self.doffs_px,
        }


class StereoRectifier:
    """Rectification maps of a calibration and the rectified pinhole (fx, fy, cx, cy), baseline."""

    def __init__(self, calib: StereoCalibration):
        self.calib = calib
        w, h = calib.image_size
        if calib.rectified:
            k = calib.k_left
            self.maps = None
            self.intrinsics = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]], np.float32)
            self.doffs_px = calib.doffs_px
        else:
            r1, r2, p1, p2, _q, _roi1, _roi2 = cv2.stereoRectify(
                calib.k_left,
                calib.dist_left,
                calib.k_right,
                calib.dist_right,
                (w, h),
                calib.rotation,
                calib.translation.reshape(3, 1),
                flags=cv2.CALIB_ZERO_DISPARITY,
                alpha=0,
            )
            self.maps = [
                cv2.initUndistortRectifyMap(k, d, r, p, (w, h), cv2.CV_32FC1)
                for k, d, r, p in (
                    (calib.k_left, calib.dist_left, r1, p1),
                    (calib.k_right, calib.dist_right, r2, p2),
                )
            ]
            self.intrinsics = np.array([p1[0, 0], p1[1, 1], p1[0, 2], p1[1, 2]], np.float32)
            self.doffs_px = 0.0
        self.baseline_m = calib.baseline_m

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rectified pair (same shapes); checks the image size against the calibration."""
        w, h = self.calib.image_size
        for name, img in (("left", left), ("right", right)):
            if np.asarray(img).shape[:2] != (h, w):
                raise ValueError(
                    f"{name} image is {np.asarray(img).shape[1::-1]} (w, h) but the calibration "
                    f"is for {(w, h)}"
                )
        if self.maps is None:
            return np.asarray(left), np.asarray(right)
        return tuple(
            cv2.remap(np.asarray(img), mx, my, cv2.INTER_LINEAR)
            for img, (mx, my) in zip((left, right), self.maps, strict=True)
        )

    def depth(
        self, left: np.ndarray, right: np.ndarray, max_disparity: int = 128
    ) -> tuple[np.ndarray, np.ndarray]:
        """(rectified left RGB, z-depth f32[H, W] m with NaN where unknown) of a raw pair."""
        l_rect, r_rect = self.rectify(left, right)
        disp = disparity(l_rect, r_rect, max_disparity)
        return l_rect, depth_from_disparity(
            disp, float(self.intrinsics[0]), self.baseline_m, self.doffs_px
        )


def middlebury_motorcycle() -> tuple[np.ndarray, np.ndarray, np.ndarray, StereoCalibration]:
    """scikit-image's Middlebury 2014 motorcycle pair (left, right uint8 [500, 741, 3], ground
    truth disparity f32 with NaN) and its calibration (from skimage's documentation)."""
    from skimage import data

    left, right, gt = data.stereo_motorcycle()
    f, cx, cy = 994.978, 311.193, 254.877
    calib = StereoCalibration.from_dict(
        {
            "image_size": [left.shape[1], left.shape[0]],
            "k_left": [[f, 0, cx], [0, f, cy], [0, 0, 1]],
            "k_right": [[f, 0, cx + 31.086], [0, f, cy], [0, 0, 1]],
            "baseline_m": 0.193001,
            "rectified": True,
            "doffs_px": 31.086,
        }
    )
    return left, right, np.asarray(gt, np.float32), calib


def disparity_errors(disp: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Coverage (share of ground-truth pixels with an estimate) and, on pixels with both, the
    shares more than 1 and 2 px off and the median absolute error (px)."""
    has_truth = np.isfinite(truth)
    both = has_truth & np.isfinite(disp)
    err = np.abs(disp[both] - truth[both])
    return {
        "coverage": float(both.sum() / max(has_truth.sum(), 1)),
        "bad1": float(np.mean(err > 1.0)),
        "bad2": float(np.mean(err > 2.0)),
        "median_px": float(np.median(err)),
        "pixels": int(both.sum()),
    }
