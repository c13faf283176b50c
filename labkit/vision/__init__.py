"""Image processing for the visual loop: camera model, dot targets of any layout,
synthetic images, spot, grid and target detection, the projected-centre correction,
exposure compensation and tracking.

The public API, re-exported here::

    from labkit import vision
    camera = vision.Camera.pal()                 # 768×576, 8 mm lens (assumptions)
    target = vision.DotGrid()                    # 5×5 spots (§2.2)
    frame = vision.render(camera, target, vision.target_pose(0.5, tilt=0.3), rng=rng, noise=2)
    points = vision.detect_grid(frame.image, (5, 5))
    ring = vision.DotTarget.square_ring()        # any layout: 12 spots, a 4×4 grid's border
    frame = vision.render(camera, ring, vision.target_pose(0.5, tilt=0.3), rng=rng, noise=2)
    points = vision.detect_target(frame.image, ring)  # in the ring's order
"""

from labkit.vision.calibration import Calibration, calibrate
from labkit.vision.camera import Camera
from labkit.vision.centre_correction import (
    correct_centroids,
    projected_centre_bias,
    projected_spot_centroids,
)
from labkit.vision.exposure import compensate_exposure, exposure_shift, image_velocity
from labkit.vision.grid import GridNotFound, detect_grid, grid_rotations, grid_spots, order_grid
from labkit.vision.hand_eye import (
    HandEye,
    HandEyeComparison,
    HandEyeStations,
    calibrate_hand_eye,
    compare_hand_eye,
    hand_eye_stations,
)
from labkit.vision.pose import estimate_pose, reprojection_error
from labkit.vision.poses import random_target_pose, target_pose, tilt_of, twist_motion
from labkit.vision.render import Frame, crop_to_target, render, spot_coverage
from labkit.vision.spot_tracker import SpotTracker
from labkit.vision.spots import Spots, detect_spots
from labkit.vision.layouts import target_symmetries
from labkit.vision.target import DotGrid, DotTarget
from labkit.vision.target_detect import TargetNotFound, detect_target, target_spots
from labkit.vision.template_calibration import TemplateCalibration, calibrate_template
from labkit.vision.tracking import GridTracker, TrackEvent, TrackUpdate

__all__ = [
    "Calibration",
    "Camera",
    "DotGrid",
    "DotTarget",
    "Frame",
    "GridNotFound",
    "GridTracker",
    "HandEye",
    "HandEyeComparison",
    "HandEyeStations",
    "SpotTracker",
    "Spots",
    "TargetNotFound",
    "TemplateCalibration",
    "TrackEvent",
    "TrackUpdate",
    "calibrate",
    "calibrate_hand_eye",
    "calibrate_template",
    "compare_hand_eye",
    "compensate_exposure",
    "correct_centroids",
    "crop_to_target",
    "detect_grid",
    "detect_spots",
    "detect_target",
    "estimate_pose",
    "exposure_shift",
    "grid_rotations",
    "grid_spots",
    "hand_eye_stations",
    "image_velocity",
    "order_grid",
    "projected_centre_bias",
    "projected_spot_centroids",
    "random_target_pose",
    "reprojection_error",
    "render",
    "spot_coverage",
    "target_pose",
    "target_spots",
    "target_symmetries",
    "tilt_of",
    "twist_motion",
]
