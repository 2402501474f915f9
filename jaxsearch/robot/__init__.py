"""Real-robot adapter: camera sources that produce the shared :class:`jaxsearch.frame.Frame`.

The frames go through the very functions the simulator uses (recognizer, attention, belief
update, planner).  ``stereo``: calibration, rectification, SGBM disparity and depth.
"""

from jaxsearch.robot.stereo import (
    CalibrationError,
    StereoCalibration,
    StereoRectifier,
    depth_from_disparity,
    disparity,
    disparity_errors,
    middlebury_motorcycle,
)

__all__ = [
    "CalibrationError",
    "StereoCalibration",
    "StereoRectifier",
    "depth_from_disparity",
    "disparity",
    "disparity_errors",
    "middlebury_motorcycle",
]
