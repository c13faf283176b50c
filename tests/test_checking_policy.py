"""The argument-checking policy (:mod:`labkit._checks`), function by function.

A value of the wrong *type* raises :class:`TypeError`, a value of the right type out of
range :class:`ValueError`, and the message names the argument and, where it has one,
its unit. ``CASES`` holds, for each public function and class of the modules below, at
least one wrong-type and one wrong-value call with the message expected; limits on the
work a call does are among the wrong values. ``test_every_public_callable_has_both_cases``
keeps the table complete: a new public function needs its two cases.

Not in the table: functions without parameters (``AlterLowLevel.tf``, ``params.table``,
``GridTracker.reset``...), and records that labkit builds and callers only read (named
tuples, dataclasses that check nothing, exceptions).
"""

from __future__ import annotations

import inspect
import math
import sys
import types
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import control  # noqa: E402

import labkit  # noqa: E402
from labkit import analysis, batch, bench, cli, controllers, design, lab, metrics, report, reproduce, sim, start  # noqa: E402
from labkit import models, motion, params, plots, polynomials  # noqa: E402
from labkit import vision  # noqa: E402
from labkit.vision import grid, moments, scenes  # noqa: E402
from labkit.vision import clicks  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from test_docstrings import MODULES, OBJECTS, _is_record, _parameters  # noqa: E402

nan, inf = math.nan, math.inf
LL = models.AlterLowLevel()
PAL = vision.Camera.pal()
GRID = vision.DotGrid()
RING = vision.DotTarget.square_ring()
POSE = vision.target_pose(0.5, 0.2)
BEHIND = np.diag([1.0, 1.0, -1.0, 1.0]) @ vision.target_pose(0.5)  # the target behind the camera
EDGE_ON = vision.target_pose(0.5, math.pi / 2)
FRAME = vision.render(PAL, GRID, POSE, rng=np.random.default_rng(0), noise=2.0, blur=0.8)
POINTS = vision.detect_grid(FRAME.image)
SPOTS = vision.detect_spots(FRAME.image)
TRACKER = vision.GridTracker()
RUN = types.SimpleNamespace(t=np.arange(3.0), x_o=np.zeros(3), x_c=np.zeros(3), t1=np.arange(2.0), x_c1=np.zeros(2),
                            t2=np.arange(1.0), x_c2=np.zeros(1), T1=0.028, n=5)
RAGGED_RUN = types.SimpleNamespace(**{**vars(RUN), "x_c": np.zeros(4)})
SLOW_ARM = models.AlterLowLevel(tau1=100.0, tau2=200.0)
_, AX = plt.subplots()
IMG = np.full((100, 100), 200, np.uint8)
SPOT_TRACKER = vision.SpotTracker("bright")
SPOT_TRACKER.start(IMG, [[50.0, 50.0]])  # started (on a blank image: the spot is lost)


def case(func, *args, raises, match, **kwargs):
    """One call of the table: ``func(*args, **kwargs)`` must raise ``raises`` matching ``match``."""
    name = getattr(func, "__qualname__", repr(func))
    return pytest.param(func, args, kwargs, raises, match, id=f"{name}-{raises.__name__}-{match[:30]}")


T, V = TypeError, ValueError

CASES = [
    # labkit.models
    case(models.check_n, "5", raises=T, match=r"n = T2/T1 must be an integer"),
    case(models.check_n, 10, raises=V, match=r"n = T2/T1 must be in 3…9"),
    case(models.G_arm, tau1="3e-3", raises=T, match=r"tau1 must be a number in s"),
    case(models.G_arm, tau2=1e-300, raises=V, match=r"tau2 must be 1e-06 s to 1000 s"),
    case(models.AlterLowLevel, T1=True, raises=T, match=r"T1 must be a number in s"),
    case(models.AlterLowLevel, tau1=1e-300, raises=V, match=r"tau1 must be 1e-06 s to 1000 s"),
    case(models.AlterLowLevel, T1=1e308, raises=V, match=r"T1 must be 1e-06 s to 1000 s"),
    case(models.AlterLowLevel, delay=-0.01, raises=V, match=r"delay must be >= 0 s"),
    case(models.AlterLowLevel, T1=1e-6, raises=V, match=r"delay / T1 asks for 37,500 whole periods.*limit is 32"),
    case(LL.arm_step, 1j, raises=T, match=r"tau must hold real numbers \(a number in s\)"),
    case(LL.arm_step, -1.0, raises=V, match=r"tau must be 0 s to 1000 s"),
    case(LL.arm_step, np.zeros(10**5), raises=V, match=r"tau may hold at most 10,000 values"),
    case(LL.lifted, 5.0, raises=T, match=r"n = T2/T1 must be an integer"),
    case(LL.lifted, 2, raises=V, match=r"n = T2/T1 must be in 3…9"),
    case(LL.resampled, "5", raises=T, match=r"n = T2/T1 must be an integer"),
    case(LL.resampled, 10, raises=V, match=r"n = T2/T1 must be in 3…9"),
    case(models.reduced_plant, 5, exact="yes", raises=T, match=r"exact must be True or False"),
    case(models.reduced_plant, 5, exact=True, low_level="ll", raises=T, match=r"low_level must be a labkit.models"),
    case(models.reduced_plant, 5, minimal=True, raises=V, match=r"exact=True"),
    case(models.reduced_plant, 3, exact=True, minimal=True, low_level=SLOW_ARM, raises=V,
         match=r"minimal=True needs the pulse response to settle within 64 T2 periods"),
    case(models.design_plant, 5, lens_gain_ratio="1", raises=T, match=r"lens_gain_ratio K_l/K̂_l must be a number"),
    case(models.design_plant, 5, lens_gain_ratio=0.0, raises=V, match=r"lens_gain_ratio K_l/K̂_l must be >= 1e-06"),
    case(models.design_plant, 5, lens_gain_ratio=1e9, raises=V, match=r"lens_gain_ratio K_l/K̂_l must be <= 1e\+06"),
    # labkit.motion
    case(motion.Step, "1", raises=T, match=r"amplitude must be a number in m"),
    case(motion.Step, 1.0, t0=nan, raises=V, match=r"t0 must be finite \(a number in s\)"),
    case(motion.Step, 1e308, raises=V, match=r"amplitude must be <= 1e\+06 m"),
    case(motion.Ramp, None, raises=T, match=r"slope must be a number in m/s"),
    case(motion.Ramp, 1e308, raises=V, match=r"slope must be <= 1e\+06 m/s"),
    case(motion.Sinusoid, frequency="1", raises=T, match=r"frequency must be a number in Hz"),
    case(motion.Sinusoid, frequency=-1.0, raises=V, match=r"frequency must be >= 0 Hz"),
    case(motion.Samples, ["a", "b"], [0, 1], raises=T, match=r"t must hold real numbers \(a number in s\), got strings such as 'a'"),
    case(motion.Samples, [0, 1], [True, False], raises=T, match=r"x must hold real numbers \(a number in m\), got bools"),
    case(motion.Samples, [1, 0], [0, 1], raises=V, match=r"sample times must be strictly increasing"),
    case(motion.Samples, range(10**12), range(10**12), raises=V, match=r"t may hold at most 10,000,000 values"),
    case(motion.as_motion, "step", raises=T, match=r"x_o must be an object motion"),
    case(motion.as_motion, 1e308, raises=V, match=r"x_o must be <= 1e\+06 m"),
    case(motion.Step(), "1", raises=T, match=r"t must hold numbers \(a number in s\)"),
    case(motion.Ramp(), [0.0, nan], raises=V, match=r"t must be finite \(a number in s\)"),
    case(motion.Sinusoid(), 1e300, raises=V, match=r"t must be within ±1e\+09 s"),
    # labkit.polynomials
    case(polynomials.as_poly, ["a"], raises=T, match=r"polynomial must hold"),
    case(polynomials.as_poly, [1j, 1], raises=T, match=r"polynomial must hold real numbers"),
    case(polynomials.as_poly, [1.0], name=5, raises=T, match=r"name must be a string"),
    case(polynomials.as_poly, [nan, 1.0], raises=V, match=r"polynomial has non-finite coefficients"),
    case(polynomials.as_poly, [[1.0, 2.0]], raises=V, match=r"polynomial must be a non-empty 1-D sequence"),
    case(polynomials.poly_from_roots, ["1"], raises=T, match=r"roots must hold numbers"),
    case(polynomials.poly_from_roots, [0.2 + 0.1j], raises=V, match=r"no conjugate partner"),
    case(polynomials.poly_from_roots, [1e200, 1e200], raises=V, match=r"not finite"),
    case(polynomials.sylvester_matrix, [1, 0], [1], 1.0, 0, raises=T, match=r"deg_x must be an integer"),
    case(polynomials.sylvester_matrix, [1, 0], [1], 0, -1, raises=V, match=r"deg_y must be >= 0"),
    case(polynomials.loop_polynomial, [1], [1], [1], [1, 0], gain="2", raises=T, match=r"gain must be a number"),
    case(polynomials.loop_polynomial, [1], [1], [1], [1, 0], gain=nan, raises=V, match=r"gain must be finite"),
    case(polynomials.loop_polynomial, [1e200], [1e200], [1], [1e200], raises=V,
         match=r"characteristic polynomial is not finite"),
    case(polynomials.spectral_radius, [True, 1], raises=T, match=r"poly must hold numbers"),
    case(polynomials.spectral_radius, [], raises=V, match=r"poly must be a non-empty"),
    case(polynomials.common_roots, [1, -1], [1, 1], rtol="0", raises=T, match=r"rtol must be a number"),
    case(polynomials.common_roots, [1, -1], [1, 1], rtol=-1.0, raises=V, match=r"rtol must be >= 0"),
    case(polynomials.solve_diophantine, [1, -1], [1], [1], "0", 0, raises=T, match=r"deg_x must be an integer"),
    case(polynomials.solve_diophantine, [1, 0, -1], [1, 0], [1, 0, 0, 0], 1, 2, raises=V,
         match=r"deg y = deg a - 1"),
    case(polynomials.solve_diophantine, [1e-204], [4, 1], [1], 0, 0, raises=V, match=r"too small for float64"),
    # labkit.params, labkit.plots
    case(params.Constant, "0.05", "s", "§1", "a period", raises=T, match=r"value must be a number in s"),
    case(params.Constant, 0.05, 5, "§1", "a period", raises=T, match=r"unit must be a string"),
    case(params.Constant, nan, "s", "§1", "a period", raises=V, match=r"value must be finite \(a number in s\)"),
    case(plots.plot_multirate, object(), raises=T, match=r"result must be a multirate run"),
    case(plots.plot_multirate, RUN, ax="axes", raises=T, match=r"ax must be matplotlib axes"),
    case(plots.plot_multirate, RUN, AX, show_object=1, raises=T, match=r"show_object must be True or False"),
    case(plots.plot_multirate, RAGGED_RUN, AX, raises=V, match=r"result.t and result.x_c must be 1-D of the same length"),
    # labkit.vision.camera
    case(vision.Camera, "a", 900.0, 0.0, 0.0, raises=T, match=r"fx must be a number in px"),
    case(vision.Camera, 900.0, 900.0, 0.0, 0.0, 768.0, raises=T, match=r"width must be an integer in px"),
    case(vision.Camera, 900.0, 900.0, 0.0, 0.0, dist="abcd", raises=T, match=r"dist must hold numbers"),
    case(vision.Camera, -1.0, 900.0, 0.0, 0.0, raises=V, match=r"fx must be > 0 px"),
    case(vision.Camera, 900.0, 900.0, 0.0, 0.0, 0, raises=V, match=r"width must be >= 1 px"),
    case(vision.Camera, 900.0, 900.0, 0.0, 0.0, dist=(0.1,) * 12, raises=V, match=r"dist must hold 4, 5 or 8"),
    case(vision.Camera.pal, "8mm", raises=T, match=r"focal_length must be a number in m"),
    case(vision.Camera.pal, 100.0, raises=V, match=r"focal_length must be <= 10 m"),
    case(vision.Camera.from_opencv, [["a"] * 3] * 3, np.zeros(5), (640, 480), raises=T, match=r"camera_matrix must hold"),
    case(vision.Camera.from_opencv, PAL.K, np.zeros(5), 640, raises=T, match=r"image_size must be a pair"),
    case(vision.Camera.from_opencv, PAL.K, np.zeros(5), (640.0, 480), raises=T,
         match=r"image_size width must be an integer in px"),
    case(vision.Camera.from_opencv, np.eye(2), np.zeros(5), (640, 480), raises=V, match=r"camera_matrix must be 3x3"),
    case(PAL.crop, 1.5, 0, 10, 10, raises=T, match=r"x0 must be an integer in px"),
    case(PAL.crop, 0, 0, 0, 10, raises=V, match=r"width must be >= 1 px"),
    case(PAL.distort, "ab", raises=T, match=r"normalised must hold numbers"),
    case(PAL.distort, [[nan, 0.0]], raises=V, match=r"normalised must be finite"),
    case(PAL.project, [["a", 0, 1]], raises=T, match=r"points_camera must hold"),
    case(PAL.project, [[0.0, 0.0, -1.0]], raises=V, match=r"not in front of the camera"),
    case(PAL.project, [[0.0, 0.0]], raises=V, match=r"points_camera must have shape \(N, 3\)"),
    case(PAL.project, [[0.0, 0.0, nan]], raises=V, match=r"points_camera must be finite \(a number in m\)"),
    case(PAL.project_object, [[0.0, 0.0, 0.0]], "pose", raises=T, match=r"cam_H_obj must hold numbers"),
    case(PAL.project_object, [[0.0, 0.0, 0.0]], np.eye(3), raises=V, match=r"cam_H_obj must be a 4x4"),
    case(PAL.world_to_screen, [[0.0, 0.0, 1.0]], None, raises=T, match=r"world_H_cam must hold numbers"),
    case(PAL.world_to_screen, [[0.0, 0.0, 1.0]], np.diag([0.0, 0.0, 0.0, 1.0]), raises=V,
         match=r"world_H_cam is singular"),
    case(PAL.undistort_pixels, [[True, 1]], raises=T, match=r"pixels must hold numbers"),
    case(PAL.undistort_pixels, [[inf, 0.0]], raises=V, match=r"pixels must be finite \(a number in px\)"),
    case(PAL.lens_gain, "x", raises=T, match=r"depth must be a number in m"),
    case(PAL.lens_gain, 0.0, raises=V, match=r"depth must be > 0 m"),
    case(PAL.lens_gain, 1e-320, raises=V, match=r"depth .* m is too small"),
    # labkit.vision.target, poses
    case(vision.DotGrid, 5.0, raises=T, match=r"rows must be an integer"),
    case(vision.DotGrid, 0, raises=V, match=r"rows must be >= 1"),
    case(vision.DotGrid, 5, 5, nan, 0.01, raises=V, match=r"spacing must be finite \(a number in m\)"),
    case(vision.DotGrid, 1000, 1000, raises=V, match=r"DotGrid asks for 1,000,000 spots; the limit is 10,000"),
    case(vision.DotGrid.single_spot, "1cm", raises=T, match=r"diameter must be a number in m"),
    case(vision.DotGrid.single_spot, -1.0, raises=V, match=r"diameter must be >= 1e-06 m"),
    case(GRID.boundaries, 2.5, raises=T, match=r"samples must be an integer"),
    case(GRID.boundaries, 2, raises=V, match=r"samples must be >= 3"),
    case(GRID.boundaries, 10**6, raises=V, match=r"boundaries asks for 25,000,000 edge points; the limit is 10,000,000"),
    case(vision.DotTarget, [["a", "b"]], raises=T, match=r"positions must hold real numbers \(a number in m\)"),
    case(vision.DotTarget, [[0.0, 0.0]], "1cm", raises=T, match=r"diameters must hold numbers \(a number in m\)"),
    case(vision.DotTarget, np.zeros((3, 3)), raises=V, match=r"positions must have shape \(N, 2\)"),
    case(vision.DotTarget, np.zeros((0, 2)), raises=V, match=r"positions must hold at least one spot"),
    case(vision.DotTarget, [[0.0, 0.0], [0.005, 0.0]], 0.01, raises=V, match=r"spots 0 and 1 overlap"),
    case(vision.DotTarget, [[0.0, 0.0], [0.05, 0.0]], [0.01, 0.01, 0.01], raises=V,
         match=r"diameters must be one number or one per spot, shape \(2,\), m"),
    case(vision.DotTarget, [[0.0, 0.0]], [-0.01], raises=V, match=r"diameters must be from 1e-06 to 10 m"),
    case(vision.DotTarget, [[20.0, 0.0]], raises=V, match=r"positions must lie within ±10 m"),
    case(vision.DotTarget.grid, 4.0, raises=T, match=r"rows must be an integer"),
    case(vision.DotTarget.grid, 4, 6, 0.01, 0.02, raises=V, match=r"spacing \(0.01 m\) must exceed the diameter"),
    case(vision.DotTarget.four_dots, "12cm", raises=T, match=r"side must be a number in m"),
    case(vision.DotTarget.four_dots, 0.12, 0.2, raises=V, match=r"spots 0 and 1 overlap"),
    case(vision.DotTarget.square_ring, 4.0, raises=T, match=r"side must be an integer"),
    case(vision.DotTarget.square_ring, 1, raises=V, match=r"side must be >= 2"),
    case(vision.DotTarget.marked_grid, marks=((0, 0.5),), raises=T, match=r"mark col must be an integer"),
    case(vision.DotTarget.marked_grid, marks=((0, 9),), raises=V, match=r"mark col must be <= 4"),
    case(vision.DotTarget.marked_grid, marks=((0, 0), (0, 0)), raises=V, match=r"marks holds the spot at row 0"),
    case(vision.DotTarget.marked_grid, mark_diameter=0.05, raises=V, match=r"spots 0 and [15] overlap"),
    case(vision.target_pose, "1", raises=T, match=r"distance must be a number in m"),
    case(vision.target_pose, 0.5, offset="ab", raises=T, match=r"offset must hold numbers"),
    case(vision.target_pose, 0.0, raises=V, match=r"distance must be > 0 m"),
    case(vision.target_pose, 0.5, tilt=nan, raises=V, match=r"tilt must be finite \(a number in rad\)"),
    case(vision.target_pose, 0.5, offset=(1, 2, 3), raises=V, match=r"offset must be \(x, y\), m"),
    case(vision.random_target_pose, 0, 0.5, 0.1, raises=T, match=r"rng must be a numpy.random.Generator"),
    case(vision.random_target_pose, np.random.default_rng(0), 0.5, -1.0, raises=V, match=r"max_tilt must be >= 0 rad"),
    case(vision.tilt_of, "x", raises=T, match=r"cam_H_obj must hold numbers"),
    case(vision.tilt_of, np.full((4, 4), nan), raises=V, match=r"cam_H_obj must be finite"),
    case(vision.twist_motion, POSE, ["a"] * 6, 0.1, raises=T, match=r"velocity must hold real numbers \(a number in m/s and rad/s\)"),
    case(vision.twist_motion, POSE, np.zeros(5), 0.1, raises=V, match=r"velocity must be a 6-vector"),
    case(vision.twist_motion, POSE, np.ones(6), 1e308, raises=V, match=r"motion over dt .* too large for float64"),
    case(vision.twist_motion, POSE, np.zeros(6), "0", raises=T, match=r"dt must be a number in s"),
    # labkit.vision.render
    case(vision.render, "camera", GRID, POSE, raises=T, match=r"camera must be a labkit.vision.Camera"),
    case(vision.render, PAL, GRID, POSE, rng=1, raises=T, match=r"rng must be a numpy.random.Generator"),
    case(vision.render, PAL, GRID, POSE, supersample=2.7, raises=T, match=r"supersample must be an integer"),
    case(vision.render, PAL, GRID, POSE, noise=-1.0, raises=V, match=r"noise must be >= 0 grey levels"),
    case(vision.render, PAL, GRID, POSE, blur=1e6, raises=V, match=r"blur must be <= 100 px"),
    case(vision.render, PAL, GRID, POSE, supersample=1000, raises=V, match=r"supersample must be <= 32"),
    case(vision.render, vision.Camera(900.0, 900.0, 1.0, 1.0, 65536, 65536), GRID, POSE, raises=V,
         match=r"camera asks for 4,294,967,296 pixels; the limit is 33,554,432"),
    case(vision.render, vision.Camera(900.0, 900.0, 1.0, 1.0, 8192, 4096), GRID, POSE, velocity=[5, 0, 0, 0, 0, 0],
         exposure=1.0, raises=V, match=r"render asks for .* pixel-instants .* the limit is 268,435,456"),
    case(vision.spot_coverage, PAL, "grid", POSE, raises=T, match=r"target must be a labkit.vision.DotTarget"),
    case(vision.spot_coverage, PAL, GRID, POSE, supersample=0, raises=V, match=r"supersample must be >= 1"),
    case(vision.crop_to_target, PAL, GRID, POSE, margin=1.5, raises=T, match=r"margin must be an integer in px"),
    case(vision.crop_to_target, PAL, GRID, POSE, margin=-1, raises=V, match=r"margin must be >= 0 px"),
    case(vision.crop_to_target, PAL, GRID, BEHIND, raises=V, match=r"not wholly in front of the camera"),
    # labkit.vision.scenes
    case(scenes.cluttered_scene, PAL, GRID, POSE, IMG, rng=1, raises=T, match=r"rng must be a numpy.random.Generator"),
    case(scenes.cluttered_scene, PAL, GRID, POSE, IMG, rng=np.random.default_rng(0), sheet_margin=0.1, raises=V,
         match=r"sheet_margin must be >= 0.5 spot spacings"),
    case(scenes.fit_background, IMG.astype(float), PAL, raises=T, match=r"background must be 8-bit grey"),
    case(scenes.fit_background, np.zeros((0, 5), np.uint8), PAL, raises=V, match=r"background must be a non-empty 2-D"),
    case(scenes.scene_set, PAL, 2.0, np.random.default_rng(0), raises=T, match=r"n must be an integer"),
    case(scenes.scene_set, PAL, 1, np.random.default_rng(0), distance=(1.0, 0.5), raises=V,
         match=r"distance\[1\] must be >= 1 m"),
    case(scenes.scene_set, PAL, 1, np.random.default_rng(0), [IMG], distance=(0.05, 0.05), raises=V,
         match=r"no pose of 200 drawn kept the whole grid 24 px inside"),
    # labkit.vision.clicks
    case(clicks.click_points, IMG, 2.0, raises=T, match=r"n must be an integer in clicks"),
    case(clicks.click_points, IMG, 2, [[1.0, 2.0]], raises=V, match=r"defaults must hold n = 2 positions"),
    # labkit.vision.exposure, centre_correction
    case(vision.image_velocity, PAL, GRID, POSE, np.zeros(6), dt="x", raises=T, match=r"dt must be a number in s"),
    case(vision.image_velocity, PAL, GRID, POSE, np.zeros(6), dt=0.0, raises=V, match=r"dt must be > 0 s"),
    case(vision.exposure_shift, PAL, GRID, POSE, np.zeros(6), 0.01, 2.5, raises=T, match=r"samples must be an integer"),
    case(vision.exposure_shift, PAL, GRID, POSE, np.zeros(6), 0.01, 0, raises=V, match=r"samples must be >= 1"),
    case(vision.exposure_shift, PAL, GRID, POSE, np.zeros(6), -1.0, raises=V, match=r"exposure must be >= 0 s"),
    case(vision.compensate_exposure, np.zeros((2, 2)), "fast", 0.01, raises=T,
         match=r"image_velocity must hold numbers \(a number in px/s\)"),
    case(vision.compensate_exposure, np.zeros((2, 2)), np.zeros(3), 0.01, raises=V,
         match=r"image_velocity must have shape \(2,\) or \(2, 2\)"),
    case(vision.projected_spot_centroids, None, GRID, POSE, raises=T, match=r"camera must be a labkit.vision.Camera"),
    case(vision.projected_spot_centroids, PAL, GRID, EDGE_ON, raises=V, match=r"seen edge-on at cam_H_obj"),
    case(vision.projected_centre_bias, PAL, GRID, [["a"] * 4] * 4, raises=T, match=r"cam_H_obj must hold real numbers"),
    case(vision.projected_centre_bias, PAL, GRID, BEHIND, raises=V, match=r"not wholly in front of the camera"),
    case(vision.correct_centroids, "x", PAL, GRID, POSE, raises=T, match=r"centroids must hold numbers"),
    case(vision.correct_centroids, np.zeros((1, 2)), PAL, GRID, POSE, raises=V,
         match=r"centroids has 1 rows, the target has 25 spots"),
    # labkit.vision.spots, grid, tracking
    case(vision.detect_spots, IMG.astype(float), raises=T, match=r"image must be 8-bit grey"),
    case(vision.detect_spots, IMG, 1, raises=T, match=r"polarity must be a string"),
    case(vision.detect_spots, IMG, downsample=4.0, raises=T, match=r"downsample must be an integer"),
    case(vision.detect_spots, IMG, downsample=0, raises=V, match=r"downsample must be >= 1"),
    case(vision.detect_spots, IMG, margin=1e3, raises=V, match=r"margin must be <= 100 px"),
    case(vision.detect_spots, IMG, min_area=-1.0, raises=V, match=r"min_area must be >= 0 px²"),
    case(SPOTS.take, ["a"], raises=T, match=r"index must be integers or a boolean mask"),
    case(SPOTS.take, [99], raises=V, match=r"index must be from -25 to 24"),
    case(vision.detect_grid, IMG, (2.5, 5), raises=T, match=r"shape rows must be an integer"),
    case(vision.detect_grid, IMG, foo=1, raises=T, match=r"unknown spot option\(s\) 'foo'"),
    case(vision.detect_grid, IMG, (1, 5), raises=V, match=r"at least 2 rows and 2 columns"),
    case(vision.detect_grid, IMG, (1000, 1000), raises=V, match=r"shape asks for 1,000,000 spots; the limit is 10,000"),
    case(vision.detect_grid, IMG, reference=np.zeros((3, 2)), raises=V, match=r"reference must have shape \(25, 2\)"),
    case(vision.grid_spots, [[0]], (5, 5), raises=T, match=r"image must be a numpy array"),
    case(vision.grid_spots, IMG, (5, 5), "grey", raises=V, match=r"polarity must be one of"),
    case(vision.order_grid, [["a", "b"]], (5, 5), raises=T, match=r"points must hold real numbers \(a number in px\)"),
    case(vision.order_grid, np.zeros((3, 3)), (5, 5), raises=V, match=r"points must have shape \(N, 2\)"),
    case(vision.order_grid, np.zeros((10**5, 2)), (5, 5), raises=V, match=r"points may hold at most 10,000 points"),
    case(vision.grid_rotations, 5, raises=T, match=r"shape must be a pair \(rows, cols\)"),
    case(vision.grid_rotations, (1, 2), raises=V, match=r"at least 2 rows"),
    case(vision.detect_target, IMG, "ring", raises=T, match=r"target must be a labkit.vision.DotTarget"),
    case(vision.detect_target, IMG, RING, foo=1, raises=T, match=r"unknown spot option\(s\) 'foo'"),
    case(vision.detect_target, IMG, RING, reference=np.zeros((3, 2)), raises=V,
         match=r"reference must have shape \(12, 2\)"),
    case(vision.detect_target, IMG, vision.DotGrid(1, 5), raises=V, match=r"no four in convex position"),
    case(vision.target_spots, IMG.astype(float), RING, raises=T, match=r"image must be 8-bit grey"),
    case(vision.target_spots, IMG, RING, "grey", raises=V, match=r"polarity must be one of"),
    case(vision.target_symmetries, (5, 5), raises=T, match=r"target must be a labkit.vision.DotTarget"),
    case(grid.match_rotation, POINTS, "x", (5, 5), raises=T, match=r"reference must hold numbers"),
    case(grid.match_rotation, POINTS[:3], POINTS, (5, 5), raises=V, match=r"points must have shape \(25, 2\)"),
    case(grid.homography_residual, [[1j, 0]] * 4, grid.lattice(2, 2), raises=T, match=r"src must hold real numbers"),
    case(grid.homography_residual, POINTS[:3], POINTS[:3], raises=V, match=r"a homography needs at least 4"),
    case(grid.lattice, 2.0, 2, raises=T, match=r"rows must be an integer"),
    case(grid.lattice, 0, 2, raises=V, match=r"rows must be >= 1"),
    case(vision.GridTracker, predict=1, raises=T, match=r"predict must be True or False"),
    case(vision.GridTracker, foo=1, raises=T, match=r"unknown spot option\(s\) 'foo'"),
    case(vision.GridTracker, margin=0.0, raises=V, match=r"margin must be > 0 px"),
    case(TRACKER.start, np.zeros((64, 64), np.uint8), "points", raises=T, match=r"points"),
    case(TRACKER.start, np.zeros((64, 64), np.uint8), np.zeros((3, 2)), raises=V, match=r"points must have shape \(25, 2\)"),
    case(vision.GridTracker, downsample=0, raises=V, match=r"downsample must be >= 1"),
    case(TRACKER.update, np.zeros((10, 10)), raises=T, match=r"image must be 8-bit grey \(dtype uint8\)"),
    case(TRACKER.update, np.zeros((0, 10), np.uint8), raises=V, match=r"image is empty"),
    case(vision.SpotTracker, 1, raises=T, match=r"polarity must be a string"),
    case(vision.SpotTracker, search="4", raises=T, match=r"search must be a number in px"),
    case(vision.SpotTracker, predict=0, raises=T, match=r"predict must be True or False"),
    case(vision.SpotTracker, "grey", raises=V, match=r"polarity must be one of"),
    case(vision.SpotTracker, search=0.0, raises=V, match=r"search must be >= 0.5 px"),
    case(vision.SpotTracker, margin=1e3, raises=V, match=r"margin must be <= 100 px"),
    case(vision.SpotTracker, min_contrast=0.0, raises=V, match=r"min_contrast must be >= 1 grey levels"),
    case(SPOT_TRACKER.start, IMG, [["a", "b"]], raises=T, match=r"points must hold real numbers \(a number in px\)"),
    case(SPOT_TRACKER.start, IMG, [[1.0, nan]], raises=V, match=r"points must be finite \(a number in px\)"),
    case(SPOT_TRACKER.start, IMG, np.zeros((3, 3)), raises=V, match=r"points must have shape \(N, 2\)"),
    case(SPOT_TRACKER.update, IMG.astype(np.int16), raises=T, match=r"image must be 8-bit grey \(dtype uint8\)"),
    case(SPOT_TRACKER.update, np.zeros((10, 10), np.uint8), raises=V, match=r"image must be 100x100 px"),
    # labkit.vision.moments
    case(moments.half_size, 1.5, raises=T, match=r"radius must be an integer in px"),
    case(moments.half_size, 0, raises=V, match=r"radius must be >= 1 px"),
    case(moments.moment_matrix, 5, dark="yes", raises=T, match=r"dark must be True or False"),
    case(moments.moment_matrix, 5, step=0, raises=V, match=r"step must be >= 1 px"),
    case(moments.moment_matrix, 10**6, raises=V, match=r"radius must be <= 512 px"),
    case(moments.gather, IMG, np.zeros((1, 2)), 5, raises=T, match=r"centres must be integer pixel positions"),
    case(moments.gather, IMG, np.array([[2, 2]]), 5, raises=V, match=r"centres: the window .* reaches outside"),
    case(moments.window_moments, IMG, np.array([[50, 50]]), "5", raises=T, match=r"radius must be an integer in px"),
    case(moments.window_moments, IMG, np.array([50, 50]), 5, raises=V, match=r"centres must have shape \(N, 2\)"),
    case(moments.ellipse_moments, IMG, (50, 50), 5.0, 3.0, "0", raises=T, match=r"angle must be a number in rad"),
    case(moments.ellipse_moments, IMG, (50, 50), 5.0, 1e-300, 0.0, raises=V, match=r"semi_minor must be >= 0.5 px"),
    case(moments.ellipse_moments, IMG, (50, 50, 1), 5.0, 3.0, 0.0, raises=V, match=r"centre must be \(u, v\), px"),
    case(moments.moments_from_sums, [["a"] * 9], np.zeros((1, 2)), raises=T, match=r"S must hold real numbers"),
    case(moments.moments_from_sums, np.zeros((3, 8)), np.zeros((3, 2)), raises=V, match=r"S must have shape \(N, 9\)"),
    case(moments.centroids_from_sums, np.zeros((3, 9)), "c", raises=T, match=r"centres must hold numbers"),
    case(moments.centroids_from_sums, np.zeros((3, 9)), np.zeros((2, 2)), raises=V,
         match=r"centres must have shape \(3, 2\)"),
    case(moments.spot_shape, "x", raises=T, match=r"cov must hold numbers \(a number in px²\)"),
    case(moments.spot_shape, np.zeros((3, 2)), raises=V, match=r"cov must have shape \(N, 3\)"),
    case(moments.plateau_level, [100.0], "x", raises=T, match=r"contrast must hold numbers \(a number in grey levels\)"),
    case(moments.plateau_level, [nan], [10.0], raises=V, match=r"background must be finite \(a number in grey levels\)"),
    case(moments.plateau_level, [100.0, 90.0], [10.0], raises=V, match=r"background and contrast must be 1-D of the same"),
    case(moments.clip_to_plateau, [[1, 2]], [1], raises=T, match=r"windows must be a uint8 numpy array"),
    case(moments.clip_to_plateau, np.zeros((2, 4), np.uint8), [300, 1], raises=V, match=r"level must be <= 255"),
]

# --- the loop, the command line and the set-up ---------------------------------------------

_P = labkit.design_plant(5)
_G = labkit.reduced_plant(5)
_STABLE = control.tf([0.5], [1, -0.5], 0.14)
_BATCH = labkit.simulate_batch(0.05, [0.05, 0.08], duration=1.0)
_SWEEP = design.sweep_proportional(_P, gains=[0.03, 0.05])
_REP = types.SimpleNamespace()  # not a Reproduction
bench.available()  # the benchmarks registered, as the command line has them

CASES += [
    case(controllers.DifferenceEquation, ["0.1"], raises=T, match=r"b must hold real numbers"),
    case(controllers.DifferenceEquation, [0.1], dt=-1.0, raises=V, match=r"dt must be > 0 s"),
    case(controllers.DifferenceEquation.from_tf, "1/z", raises=T, match=r"tf must be a python-control"),
    case(controllers.DifferenceEquation.from_tf, control.tf([1, 0, 0], [1, 0.5], 0.14), raises=V, match=r"improper"),
    case(controllers.proportional(0.1).step, "1", raises=T, match=r"error must be a number in m"),
    case(controllers.proportional(0.1).step, nan, raises=V, match=r"error must be finite \(a number in m\)"),
    case(controllers.proportional, 0.05 + 1j, raises=T, match=r"K must be a number in \(m/tick\)/m"),
    case(controllers.proportional, inf, raises=V, match=r"K must be finite"),
    case(controllers.as_controller, "0.05", raises=T, match=r"controller must be a gain"),
    case(controllers.as_controller, 0.05, dt=0.0, raises=V, match=r"dt must be > 0 s"),
    case(controllers.retimed, object(), 0.1, raises=T, match=r"controller must be a gain"),
    case(controllers.retimed, controllers.PID(1.0, u_max=1.0), 0.1, raises=V, match=r"only a linear controller"),
    case(controllers.PolePlacement, ["1"], [1.0], 0.14, [0.1], _P, 1.0, raises=T, match=r"b must hold real numbers"),
    case(controllers.PolePlacement, [1.0], [1.0], 0.0, [0.1], _P, 1.0, raises=V, match=r"dt must be > 0 s"),
    case(controllers.SmithPredictor, 0.1, _G, 1.0, raises=T, match=r"delay must be an integer in samples"),
    case(controllers.SmithPredictor, 0.1, _G, 10**9, raises=V, match=r"delay must be <= 200 samples"),
    case(controllers.SmithPredictor(0.1, _G, 1).step, None, raises=T, match=r"error must be a number in m"),
    case(controllers.SmithPredictor(0.1, _G, 1).step, -inf, raises=V, match=r"error must be finite"),
    case(controllers.PID, "x", raises=T, match=r"Kp must be a number in \(m/tick\)/m"),
    case(controllers.PID, 1.0, Tf=-1.0, raises=V, match=r"Tf must be >= 0 s"),
    case(controllers.PID(0.1).step, [0.1], raises=T, match=r"error must be a number in m"),
    case(controllers.PID(0.1).step, nan, raises=V, match=r"error must be finite"),
    case(analysis.closed_loop, 0.05, "P", raises=T, match=r"plant must be a python-control"),
    case(analysis.closed_loop, controllers.proportional(0.05, dt=0.1), _P, raises=V, match=r"dt = 0.1 s"),
    case(analysis.characteristic_polynomial, [0.05], _P, raises=T, match=r"controller must be a gain"),
    case(analysis.characteristic_polynomial, controllers.proportional(0.05, dt=0.1), _P, raises=V, match=r"0.1 s"),
    case(analysis.ultimate_gain, _P, k_max="1", raises=T, match=r"k_max must be a number"),
    case(analysis.ultimate_gain, _P, k_max=-1.0, raises=V, match=r"k_max must be > 0"),
    case(analysis.is_stable, 0.5, raises=T, match=r"the closed loop must be a python-control"),
    case(analysis.is_stable, control.tf([nan], [1, -0.5], 0.14), raises=V, match=r"finite real coefficients"),
    case(analysis.radius_is_stable, "0.5", raises=T, match=r"rho must"),
    case(analysis.radius_is_stable, -0.5, raises=V, match=r"rho is a pole modulus and must be >= 0"),
    case(design.sweep_proportional, _P, gains=["0.05"], raises=T, match=r"gains must hold real numbers"),
    case(design.sweep_proportional, _P, resolution=1e-7, raises=V, match=r"resolution asks for .* gains; the limit"),
    case(design.best_proportional_gain, _P, 3, raises=T, match=r"criterion must be a string"),
    case(design.best_proportional_gain, _P, "fast", raises=V, match=r"criterion must be one of"),
    case(_SWEEP.score, None, raises=T, match=r"criterion must be a string"),
    case(_SWEEP.score, "iae", max_overshoot=-1.0, raises=V, match=r"max_overshoot must be >= 0 %"),
    case(_SWEEP.best, "iae", max_overshoot="1", raises=T, match=r"max_overshoot must be a number in %"),
    case(_SWEEP.best, "fastest", raises=V, match=r"criterion must be one of"),
    case(design.pole_placement, _P, ["0.1"] * 5, raises=T, match=r"poles must hold numbers"),
    case(design.pole_placement, _P, [0.1] * 100, raises=V, match=r"poles asks for 100 closed-loop poles"),
    case(design.tune_pid, _G, [0.1], Tf="0", raises=T, match=r"Tf must be a number in s"),
    case(design.tune_pid, _G, np.ones(1000), Ki=np.ones(100), raises=V, match=r"the PID grid asks for"),
    case(sim.simulate, 1.0, 0.05, n=5.0, raises=T, match=r"n = T2/T1 must be an integer"),
    case(sim.simulate, 1.0, 0.05, duration=1e7, raises=V, match=r"duration asks for .* ticks of T1"),
    case(sim.open_loop, "0.001", raises=T, match=r"increment must be a number in m/tick"),
    case(sim.open_loop, 0.001, duration=-1.0, raises=V, match=r"duration must be > 0 s"),
    case(sim.simulate(0.01, 0.05, duration=0.5).plot, title=3, raises=T, match=r"title"),
    case(sim.simulate(0.01, 0.05, duration=0.5).plot, ax="left", raises=T, match=r"ax"),
    case(batch.simulate_batch, 1.0, [0.05], delay="0.03", raises=T, match=r"delay must hold numbers \(a number in s\)"),
    case(batch.simulate_batch, 1.0, [0.05], duration=1e8, raises=V, match=r"duration asks for"),
    case(batch.controller_coefficients, [object()], raises=T, match=r"controller must be a gain"),
    case(batch.controller_coefficients, [controllers.PID(0.1, u_max=1.0)], raises=V, match=r"linear controllers only"),
    case(_BATCH.camera, 1.0, raises=T, match=r"i must be an integer"),
    case(_BATCH.camera, 2, raises=V, match=r"i must be <= 1"),
    case(_BATCH.final_error, "1", raises=T, match=r"reference must be a number in m"),
    case(_BATCH.final_error, nan, raises=V, match=r"reference must be finite"),
    case(metrics.step_metrics, ["0", "1"], [0, 1], raises=T, match=r"t must hold real numbers \(a number in s\)"),
    case(metrics.step_metrics, [0, 1], [0, 1], tail=2.0, raises=V, match=r"tail must be a fraction in \(0, 1\)"),
    case(metrics.ramp_metrics, [0, 1], [0, 1], "1", raises=T, match=r"slope must be a number"),
    case(metrics.ramp_metrics, [0, 1, 1], [0, 1, 2], 1.0, raises=V, match=r"t must be strictly increasing"),
    case(metrics.loop_step_metrics, _STABLE, amplitude="1", raises=T, match=r"amplitude must be a number"),
    case(metrics.loop_step_metrics, _STABLE, duration=1e8, raises=V, match=r"duration asks for .* samples"),
    case(metrics.loop_ramp_metrics, _STABLE, slope=1j, raises=T, match=r"slope must be a number"),
    case(metrics.loop_ramp_metrics, _STABLE, duration=-1.0, raises=V, match=r"duration must be > 0 s"),
    case(reproduce.reproduce, 5.0, raises=T, match=r"n = T2/T1 must be an integer"),
    case(reproduce.reproduce, 2, raises=V, match=r"n = T2/T1 must be in 3…9"),
    case(report.format_text, _REP, raises=T, match=r"rep must be a labkit.reproduce.Reproduction"),
    case(report.as_json, None, raises=T, match=r"rep must be a labkit.reproduce.Reproduction"),
    case(report.check_figures_directory, 3, raises=T, match=r"directory must be a path"),
    case(report.write_figures, _REP, "figures", raises=T, match=r"rep must be a labkit.reproduce.Reproduction"),
    case(cli.figures_directory, 3, raises=T, match=r"--figures must be a directory name"),
    case(cli.figures_directory, "", raises=V, match=r"empty"),
    case(lab.command, "--no-browser", raises=T, match=r"extra"),
    case(labkit.data_path, 3, raises=T, match=r"data_path part"),
    case(labkit.data_path, "..", raises=V, match=r"data_path part"),
    case(labkit.notebook_setup, 1.5, raises=T, match=r"seed must be an integer"),
    case(labkit.notebook_setup, -1, raises=V, match=r"seed must be >= 0"),
    case(start.venv_python, 3, raises=T, match=r"venv must be a path"),
    case(start.fingerprint, 3, raises=T, match=r"project must be a path"),
    case(start.fingerprint, "/nonexistent-labkit-project", raises=V, match=r"project: .* has no environment.txt"),
    case(start.ensure_environment, 3, raises=T, match=r"project must be a path"),
    case(start.ensure_environment, "/nonexistent-labkit-project", raises=V, match=r"no environment.txt"),
    case(bench.Measurement.note, 3, raises=T, match=r"text must be a string"),
    case(bench.benchmark("sim"), lambda: None, raises=V, match=r"registered twice"),
    case(bench.benchmark, 3, raises=T, match=r"name must be a string"),
    case(bench.best_time, lambda: None, repeat=1.5, raises=T, match=r"repeat must be an integer"),
    case(bench.best_time, lambda: None, number=0, raises=V, match=r"number must be >= 1"),
    case(bench.run, "sim", raises=T, match=r"names must be a list of benchmark names"),
    case(bench.run, ["no-such-benchmark"], raises=V, match=r"unknown benchmark"),
]

from labkit.alter import protocol  # noqa: E402

CASES += [
    case(protocol.crc16, [1, 2], raises=T, match=r"data must be bytes"),
    case(protocol.Frame, "STOP", 0, raises=T, match=r"type must be an integer"),
    case(protocol.Frame, 99, 0, raises=V, match=r"type must be one of"),
    case(protocol.encode, b"\x81", raises=T, match=r"frame must be a labkit.alter.protocol.Frame"),
    case(protocol.Parser().feed, "text", raises=T, match=r"data must be bytes"),
    case(protocol.Start, "0.028", raises=T, match=r"period must be a number in s"),
    case(protocol.Start, -0.028, raises=V, match=r"period must be > 0 s"),
    case(protocol.Correction, ["0"] * 6, raises=T, match=r"delta must hold"),
    case(protocol.Correction, [0.0] * 5, raises=V, match=r"delta must hold six values"),
    case(protocol.Ack, 1.0, [0.0] * 6, raises=T, match=r"acked must be an integer"),
    case(protocol.Ack, 256, [0.0] * 6, raises=V, match=r"acked must be <= 255"),
    case(protocol.Nak, "1", raises=T, match=r"refused must be an integer"),
    case(protocol.Nak, 1, 300, raises=V, match=r"reason must be <= 255"),
    case(protocol.Status, None, raises=T, match=r"state must be an integer"),
    case(protocol.Status, 0, -1, raises=V, match=r"flags must be >= 0"),
    case(protocol.Fault, 1, 3, raises=T, match=r"text must be a string"),
    case(protocol.Fault, 1, "x" * 300, raises=V, match=r"at most 255 bytes"),
    case(protocol.pack, "STOP", 0, raises=T, match=r"message must be one of"),
    case(protocol.pack, protocol.Stop(), 256, raises=V, match=r"seq must be <= 255"),
    case(protocol.unpack, b"\x81", raises=T, match=r"frame must be a labkit.alter.protocol.Frame"),
]

from labkit import recording  # noqa: E402
from labkit.alter import emulator  # noqa: E402
from labkit.alter import limits as alter_limits  # noqa: E402
from labkit.alter import driver as alter_driver  # noqa: E402

CASES += [
    case(alter_driver.InProcessLink, "emulator", raises=T, match=r"emulator must be"),
    case(alter_driver.AlterDriver, object(), raises=T, match=r"link must have"),
    case(alter_driver.AlterDriver, alter_driver.InProcessLink(emulator.Emulator()), max_missed=0, raises=V,
         match=r"max_missed must be >= 1"),
    case(alter_driver.InProcessLink(emulator.Emulator()).refusal, "3", raises=T, match=r"seq must be an integer"),
    case(alter_driver.InProcessLink(emulator.Emulator()).refusal, 256, raises=V, match=r"seq must be <= 255"),
]

CASES += [
    case(alter_limits.Limits, max_accel="1", raises=T, match=r"max_accel must hold"),
    case(alter_limits.Limits, max_speed=0.0, raises=V, match=r"max_speed must be > 0"),
    case(alter_limits.Limiter, "limits", 0.028, raises=T, match=r"limits must be"),
    case(alter_limits.Limiter, alter_limits.Limits(), 0.0, raises=V, match=r"T1 must be > 0 s"),
    case(alter_limits.Limiter(alter_limits.Limits(), 0.028).limit, [0.0] * 6, "0", raises=T, match=r"vision_age"),
    case(alter_limits.Limiter(alter_limits.Limits(), 0.028).limit, [0.0] * 6, -1.0, raises=V, match=r"vision_age"),
]

CASES += [
    case(emulator.Faults, drop="0.1", raises=T, match=r"drop must be a number"),
    case(emulator.Faults, corrupt=2.0, raises=V, match=r"corrupt must be <= 1"),
    case(emulator.Emulator, "paper", raises=T, match=r"low_level must be"),
    case(bench.count_setting, 3, 10, 1, 100, "cycles", raises=T, match=r"variable must be a string"),
    case(bench.count_setting, "LABKIT_UNSET_COUNT", 10, 5, 1, "cycles", raises=V, match=r"maximum must be >= 5"),
    case(emulator.true_low_level, "rng", raises=T, match=r"rng must be a numpy.random.Generator"),
    case(emulator.true_low_level, np.random.default_rng(0), 0.9, raises=V, match=r"spread must be <= 0.5"),
    case(emulator.Faults, stall_cycles=0, raises=V, match=r"stall_cycles must be >= 1"),
    case(emulator.Emulator, speed_limit=0.0, raises=V, match=r"speed_limit must be > 0 m/s"),
    case(emulator.Emulator, arm="puma560", raises=T, match=r"arm must be a labkit.kinematics.Puma560, got str"),
    case(emulator.Emulator, joints=[0.0] * 6, raises=V, match=r"joints, rad, need an arm: got \[0.0"),
]

from labkit import experiment  # noqa: E402
from labkit.alter import arm as alter_arm  # noqa: E402
from labkit.alter import commands as alter_commands  # noqa: E402
from labkit.alter import serial_link, server  # noqa: E402
from labkit.kinematics import Puma560  # noqa: E402


def _running_model_arm():
    arm = alter_arm.ModelArm()
    arm.start()
    return arm


_TCP_SERVER = server.EmulatorServer(emulator.Emulator(), transport="tcp")  # never served: refuses its cycles
CASES += [
    case(alter_arm.ArmBase, "limits", raises=T, match=r"limits must be"),
    case(alter_arm.ArmBase, None, 0.0, raises=V, match=r"T1 must be > 0 s"),
    case(_running_model_arm().step, [0.0] * 6, "0", raises=T, match=r"vision_age"),
    case(_running_model_arm().step, [0.0] * 6, -1.0, raises=V, match=r"vision_age must be >= 0 s"),
    case(alter_arm.open_arm, model="yes", raises=T, match=r"model must be"),
    case(alter_arm.open_arm, "/dev/ttyS0", model=True, raises=V, match=r"model=True runs the model itself"),
    case(alter_arm.open_arm, arm="puma560", raises=T, match=r"arm must be a labkit.kinematics.Puma560"),
    case(alter_arm.open_arm, "/dev/ttyS0", arm=Puma560(), raises=V, match=r"arm is the default emulator's"),
    case(serial_link.SerialLink, 3, raises=T, match=r"url must be a string"),
    case(serial_link.SerialLink, "loop://", 0.0, raises=V, match=r"T1 must be > 0 s"),
    case(server.EmulatorServer, "emulator", raises=T, match=r"emulator must be"),
    case(server.EmulatorServer, emulator.Emulator(), transport="udp", raises=V, match=r"transport must be one of"),
    case(server.EmulatorProcess, 3, raises=T, match=r"options must be a string"),
    # the timeout is checked before the process is touched: no process is started for these
    case(server.EmulatorProcess.stop, None, "5", raises=T, match=r"timeout must be a number"),
    case(server.EmulatorProcess.stop, None, -1.0, raises=V, match=r"timeout must be >= 0 s"),
    case(_TCP_SERVER.serve, "3", raises=T, match=r"cycles must be an integer"),
    case(_TCP_SERVER.serve, 0, raises=V, match=r"cycles must be >= 1"),
    case(experiment.visual_loop, "robot", 0.01, 0.04, raises=T, match=r"arm must be an arm"),
    case(experiment.visual_loop, alter_arm.ModelArm(), 0.01, 0.04, cycles=0, raises=V, match=r"cycles must be >= 1"),
    case(alter_limits.Limiter(alter_limits.Limits(), 0.028).begin_stop, 3, raises=T, match=r"reason must be"),
    case(alter_commands.describe_limits, "limits", raises=T, match=r"limits must be"),
    case(alter_commands.Progress, 3, raises=T, match=r"label must be a string"),
    case(experiment.cycle_row, "cycle", raises=T, match=r"cycle must be"),
]

from labkit import loop_vision  # noqa: E402
from labkit.vision import frames as vision_frames  # noqa: E402

CASES += [
    case(vision_frames.CameraFrames, 1.5, raises=T, match=r"device must be an integer"),
    case(vision_frames.CameraFrames, -1, raises=V, match=r"device must be >= 0"),
    case(vision_frames.FolderFrames, 3, raises=T, match=r"path must be a folder"),
    case(vision_frames.FolderFrames, ".", rate=-1.0, raises=V, match=r"rate must be > 0 frames/s"),
    case(vision_frames.RenderedFrames, PAL, "target", lambda t: POSE, raises=T, match=r"target must be"),
    case(vision_frames.RenderedFrames, PAL, GRID, lambda t: POSE, blur=-1.0, raises=V, match=r"blur must be >= 0 px"),
    case(vision_frames.parse_source, 3, raises=T, match=r"spec must be a string"),
    case(vision_frames.parse_source, "", raises=V, match=r"spec must name a source"),
    case(loop_vision.LoopScene, "0.5", raises=T, match=r"depth must be a number in m"),
    case(loop_vision.LoopScene, 0.5, "z", raises=V, match=r"axis must be x or y on frames"),
    case(loop_vision.SpotMeasure, 3, raises=T, match=r"polarity must be a string"),
    case(loop_vision.SpotMeasure, reference=(1.0, nan), raises=V, match=r"reference must be finite"),
    case(loop_vision.SpotMeasure().offset, IMG, 3, raises=T, match=r"axis must be a string"),
    case(loop_vision.SpotMeasure().offset, IMG, "z", raises=V, match=r"axis must be x or y on frames"),
    case(loop_vision.loop_frames, "render", "arm", raises=T, match=r"arm must be an arm"),
    case(loop_vision.loop_frames, "render", alter_arm.ModelArm(), axis="rz", raises=V, match=r"axis must be x or y"),
]

_REC_UNITS = {"t": "s"}
CASES += [
    case(recording.RecordingWriter, 3, ["t"], _REC_UNITS, "emulator", raises=T, match=r"path must be a path"),
    case(recording.RecordingWriter, "/nonexistent-labkit/x.txt", ["t"], _REC_UNITS, "robot data", raises=V,
         match=r"source must be one of"),
    case(recording.load, 3, raises=T, match=r"path must be a path"),
    case(recording.check_new, 3, raises=T, match=r"path must be a path"),
]

from labkit import geometry  # noqa: E402

CASES += [
    case(geometry.as_transform, "H", "x", raises=T, match=r"H must hold numbers \(a number in m\)"),
    case(geometry.as_transform, "H", np.diag([2.0, 1, 1, 1]), raises=V, match=r"H's rotation block must be orthonormal"),
    case(geometry.transform, "R", raises=T, match=r"rotation must hold numbers"),
    case(geometry.transform, None, (1.0, 2.0), raises=V, match=r"translation must hold 3 values \(m\)"),
    case(geometry.inverse, [["a"] * 4] * 4, raises=T, match=r"H must hold"),
    case(geometry.inverse, np.eye(3), raises=V, match=r"H must be a 4x4 homogeneous transform, got shape \(3, 3\)"),
    case(geometry.compose, np.eye(4), "x", raises=T, match=r"transforms\[1\] must hold"),
    case(geometry.compose, np.eye(4), np.zeros((4, 4)), raises=V, match=r"transforms\[1\] must have the last row"),
    case(geometry.apply, np.eye(4), "p", raises=T, match=r"points must hold"),
    case(geometry.apply, np.eye(4), np.zeros((2, 2)), raises=V, match=r"points must have shape \(n, 3\)"),
    case(geometry.pose_vector, "H", raises=T, match=r"H must hold"),
    case(geometry.pose_vector, np.zeros((4, 4)), raises=V, match=r"H must have the last row"),
    case(geometry.from_pose_vector, ["a"] * 6, raises=T, match=r"p must hold"),
    case(geometry.from_pose_vector, [0.0] * 5, raises=V, match=r"p must hold 6 values \(m and rad\)"),
    case(geometry.rpy, "H", raises=T, match=r"H must hold"),
    case(geometry.rpy, np.eye(5), raises=V, match=r"H must be a 4x4"),
    case(geometry.difference, np.eye(4), "H", raises=T, match=r"desired must hold"),
    case(geometry.difference, np.eye(4), np.eye(3), raises=V, match=r"desired must be a 4x4"),
    case(geometry.transform_error, np.eye(4), "H", raises=T, match=r"reference must hold"),
    case(geometry.transform_error, np.eye(3), np.eye(4), raises=V, match=r"H must be a 4x4"),
    case(geometry.average, "poses", raises=T, match=r"transforms must hold"),
    case(geometry.average, [np.eye(4)], [-1.0], raises=V, match=r"weights must be >= 0 and not all zero"),
]

_UV = vision.Camera.pal().project_object(vision.DotGrid().centres(), vision.target_pose(0.5))
CASES += [
    case(vision.estimate_pose, _UV, vision.DotGrid(), "camera", raises=T, match=r"camera must be a labkit.vision.Camera"),
    case(vision.estimate_pose, _UV[:5], vision.DotGrid(), vision.Camera.pal(), raises=V,
         match=r"points must have shape \(25, 2\), got \(5, 2\)"),
    case(vision.reprojection_error, _UV, "grid", vision.Camera.pal(), np.eye(4), raises=T,
         match=r"target must be a labkit.vision.DotTarget"),
    case(vision.reprojection_error, _UV, vision.DotGrid(), vision.Camera.pal(), np.eye(3), raises=V,
         match=r"cam_H_obj must be a 4x4"),
]

CASES += [
    case(vision.calibrate, "views", vision.DotGrid(), raises=T, match=r"views must be a list of images or of point"),
    case(vision.calibrate, [_UV] * 2, vision.DotGrid(), image_size=(768, 576), raises=V,
         match=r"views must hold 3 to 1000 views, got 2"),
]

CASES += [
    case(vision.calibrate_template, "views", vision.DotGrid(), vision.Camera.pal(), raises=T,
         match=r"views must be a list of point arrays, \(n, 2\) px each, got str"),
    case(vision.calibrate_template, [_UV] * 2, vision.DotGrid(), vision.Camera.pal(), raises=V,
         match=r"views must hold 3 to 200 views, got 2"),
]

from labkit.vision import hand_eye  # noqa: E402

_STATIONS = hand_eye.hand_eye_stations(np.random.default_rng(0), np.eye(4), vision.target_pose(0.5), 4)
_W, _C = _STATIONS.world_H_gripper, _STATIONS.cam_H_target
CASES += [
    case(hand_eye.calibrate_hand_eye, "poses", _C, raises=T, match=r"world_H_gripper must hold numbers \(a number in m\)"),
    case(hand_eye.calibrate_hand_eye, _W[:2], _C[:2], raises=V, match=r"at least 3 stations, got 2"),
    case(hand_eye.compare_hand_eye, _W, [["a"] * 4] * 4, raises=T, match=r"cam_H_target must hold real numbers"),
    case(hand_eye.compare_hand_eye, _W, _C[:3], raises=V, match=r"world_H_gripper holds 4 stations and cam_H_target 3"),
    case(hand_eye.hand_eye_stations, 0, np.eye(4), np.eye(4), raises=T, match=r"rng must be a numpy.random.Generator"),
    case(hand_eye.hand_eye_stations, np.random.default_rng(0), np.eye(4), np.eye(4), 2, raises=V,
         match=r"n must be >= 3 stations"),
    case(hand_eye.compare_hand_eye(_W, _C).table, "H", raises=T, match=r"reference must hold numbers"),
    case(hand_eye.compare_hand_eye(_W, _C).table, np.eye(3), raises=V, match=r"reference must be a 4x4"),
]

from labkit import ibvs  # noqa: E402

_S4 = [[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]]
CASES += [
    case(ibvs.features, [[1.0, 2.0]], "camera", raises=T, match=r"camera must be a labkit.vision.Camera"),
    case(ibvs.features, np.zeros((3, 3)), vision.Camera.pal(), raises=V, match=r"pixels must have shape \(N, 2\)"),
    case(ibvs.interaction_matrix, _S4, "1", raises=T, match=r"depths must hold numbers \(a number in m\)"),
    case(ibvs.interaction_matrix, _S4, [1.0, -1.0, 1.0, 1.0], raises=V,
         match=r"depths must be >= 1e-06 m everywhere \(points in front of the camera\), got -1.0 for point 1"),
    case(ibvs.camera_motion, _S4, _S4, 1.0, interaction=2, raises=T, match=r"interaction must be a string"),
    case(ibvs.camera_motion, _S4[:2], _S4[:2], 1.0, raises=V, match=r"features must hold at least 3 points"),
    case(ibvs.target_features, np.eye(4), "grid", raises=T, match=r"target must be a labkit.vision.DotTarget"),
    case(ibvs.target_features, np.eye(4), vision.DotGrid(), raises=V, match=r"depths must be >= 1e-06 m"),
    case(ibvs.target_depths, [["a"] * 4] * 4, vision.DotGrid(), raises=T, match=r"cam_H_obj must hold"),
    case(ibvs.target_depths, np.eye(3), vision.DotGrid(), raises=V, match=r"cam_H_obj must be a 4x4"),
]

from labkit import kinematics  # noqa: E402

_ARM = kinematics.Puma560()
CASES += [
    case(_ARM.forward, "q", raises=T, match=r"q must hold numbers \(a number in rad\)"),
    case(_ARM.forward, [0.0] * 5, raises=V, match=r"q must hold 6 values \(rad\), got shape \(5,\)"),
    case(_ARM.link_frames, "q", raises=T, match=r"q must hold numbers \(a number in rad\)"),
    case(_ARM.link_frames, [0.0] * 5, raises=V, match=r"q must hold 6 values \(rad\), got shape \(5,\)"),
    case(_ARM.check, ["a"] * 6, raises=T, match=r"q must hold"),
    case(_ARM.check, [0.0] * 7, raises=V, match=r"q must hold 6 values \(rad\)"),
    case(_ARM.inverse, "H", _ARM.ready, raises=T, match=r"H must hold"),
    case(_ARM.inverse, np.eye(4), [0.0] * 3, raises=V, match=r"near must hold 6 values \(rad\)"),
    case(_ARM.move, _ARM.ready, "H", raises=T, match=r"correction must hold"),
    case(_ARM.move, _ARM.ready, np.eye(3), raises=V, match=r"correction must be a 4x4"),
    case(kinematics.world_axes_pose, "H", [0.0] * 6, raises=T, match=r"start must hold"),
    case(kinematics.world_axes_pose, np.eye(4), [0.0] * 5, raises=V, match=r"offset must hold 6 values \(m and rad\)"),
    case(kinematics.world_axes_step, np.eye(4), "H", raises=T, match=r"pose must hold"),
    case(kinematics.world_axes_step, np.eye(3), np.eye(4), raises=V, match=r"correction must be a 4x4"),
]

from labkit import arm_plot  # noqa: E402

_FIG3D = plt.figure()
AX3D = _FIG3D.add_subplot(projection="3d")
CASES += [
    case(arm_plot.draw_arm, _ARM.ready, ax=AX, raises=T, match=r"ax must be 3-D matplotlib axes"),
    case(arm_plot.draw_arm, _ARM.ready, ax=AX3D, frame_size=-0.1, raises=V, match=r"frame_size must be > 0 m"),
    case(arm_plot.draw_run, _ARM.ready, _ARM.ready, ax=AX3D, labels="ab", raises=T,
         match=r"labels must be a pair of strings"),
    case(arm_plot.draw_run, [0.0] * 5, _ARM.ready, ax=AX3D, raises=V, match=r"q_start must hold 6 values \(rad\)"),
]

from labkit import pbvs, pbvs_arm, servo  # noqa: E402

_HD = vision.target_pose(0.5)
_SERVO = servo.Servo(_HD, 0.05)
CASES += [
    case(pbvs.simulate, _HD, _HD, 0.05, law=1, raises=T, match=r"law must be"),
    case(pbvs.simulate, _HD, _HD, 0.05, duration=-1.0, raises=V, match=r"duration must be > 0 s, got -1.0"),
    case(pbvs.simulate(_HD, _HD, 0.05, duration=0.2, kinematics_check=False).continuous, 2.5, raises=T,
         match=r"points_per_tick must be an integer"),
    case(pbvs.simulate(_HD, _HD, 0.05, duration=0.2, kinematics_check=False).continuous, 0, raises=V,
         match=r"points_per_tick must be >= 1"),
    case(servo.Servo, "H", 0.05, raises=T, match=r"desired must hold"),
    case(servo.Servo, _HD, 0.05, n=10, raises=V, match=r"n must be"),
    case(_SERVO.camera_correction, "points", raises=T, match=r"points must hold"),
    case(_SERVO.camera_correction, np.zeros((3, 2)), raises=V, match=r"points must have shape \(25, 2\)"),
    case(_SERVO.error, np.zeros((25, 2)) + 300, "H", raises=T, match=r"world_H_gripper must hold"),
    case(_SERVO.error, np.zeros((25, 2)) + 300, np.eye(3), raises=V, match=r"world_H_gripper must be a 4x4"),
    case(_SERVO.pose_error, "H", np.eye(4), raises=T, match=r"cam_H_obj must hold"),
    case(_SERVO.pose_error, np.eye(4), np.eye(3), raises=V, match=r"world_H_gripper must be a 4x4"),
    case(pbvs_arm.run, "arm", _HD, _HD, 0.05, raises=T, match=r"arm must be an arm of labkit.alter.arm"),
    case(pbvs_arm.run, alter_arm.ModelArm(), _HD, _HD, 0.05, cycles=0, raises=V, match=r"cycles must be >= 1"),
    case(_SERVO.step, ["a"] * 6, raises=T, match=r"error must hold"),
    case(_SERVO.step, [0.0] * 5, raises=V, match=r"error must hold 6 values \(m and rad\)"),
    case(servo.Servo(_HD, 0.05).reset, "H", raises=T, match=r"axes_start must hold"),
    case(servo.Servo(_HD, 0.05).reset, np.diag([1.0, 1.0, 2.0, 1.0]), raises=V, match=r"axes_start's rotation block"),
]

from labkit import widgets  # noqa: E402

CASES += [
    case(widgets.build, "draw", K=(0.0, 1.0, 0.1), raises=T, match=r"draw must be callable"),
    case(widgets.build, print, K=(1.0, 0.0, 0.1), raises=V, match=r"K must be \(min, max, step"),
    case(widgets.explore, print, K="x", raises=T, match=r"K must be an ipywidgets control"),
    case(widgets.explore, print, raises=V, match=r"at least one control"),
]

from labkit import diagrams  # noqa: E402

CASES += [
    case(diagrams.Block, 1, raises=T, match=r"label must be a string"),
    case(diagrams.Block, "a", kind="T3", raises=V, match=r"kind must be one of"),
    case(diagrams.Junction, side=1, raises=T, match=r"side must be a string"),
    case(diagrams.Junction, sign="*", raises=V, match=r"sign must be '\+' or '-'"),
    case(diagrams.block_diagram, "abc", raises=T, match=r"items must be a list"),
    case(diagrams.block_diagram, ["a", "b"], loop=True, raises=V, match=r"a loop must start with a Junction"),
]

from labkit import identification, validation  # noqa: E402
from labkit.recording import Recording  # noqa: E402


def _recording(**meta):
    """A recording of a run that did not move, in memory: enough for the checks (None drops an entry)."""
    header = dict(source="emulator", columns=["seq", "x", "sent_x", "flags"],
                  units={"seq": "1", "x": "m", "sent_x": "m", "flags": "1"}, T1=0.028, n=5, axis="x",
                  controller="p", gain=0.04, step=0.01, cycles=20, lens_gain=2000.0, lens_gain_estimate=2000.0)
    header.update(meta)
    data = {"seq": np.arange(20.0), "x": np.zeros(20), "sent_x": np.zeros(20), "flags": np.zeros(20)}
    return Recording("run.txt", {k: v for k, v in header.items() if v is not None}, data)


_EXP = validation.load_experiment(_recording())
_EST = identification.Estimate("delay", "s", 0.0375, True, 0.001, 0.0355, 0.0395, 0.0375)
CASES += [
    case(validation.load_experiment, 5, raises=T, match=r"source must be a path or a labkit.recording.Recording"),
    case(validation.load_experiment, _recording(gain=None), raises=V,
         match=r"run.txt: the header has no 'gain' \(the proportional gain K"),
    case(validation.fit_metrics, ["a"], [1.0], raises=T, match=r"measured must hold real numbers \(a number in m\)"),
    case(validation.fit_metrics, [1.0, 2.0, 3.0], [1.0, 2.0], raises=V,
         match=r"measured and model must be 1-D of the same length >= 2, m, got 3 and 2"),
    case(validation.validate, "run.txt", raises=T, match=r"experiment must be an Experiment"),
    case(validation.validate, _EXP, lens_ratio=10.0, raises=V, match=r"lens_ratio K_l/K̂_l must be <= 4, got 10.0"),
    case(validation.summarize, "fits", raises=T, match=r"fits must be a list of RunFit or FitMetrics"),
    case(validation.summarize, [validation.FitMetrics(0.0, 100.0, 0.0)], raises=V,
         match=r"fits must hold at least 2 runs for a spread, got 1"),
    case(identification.identify, "run.txt", raises=T, match=r"experiments must be an Experiment or a non-empty list"),
    case(identification.identify, _EXP, free=("gain",), raises=V, match=r"free parameter must be one of"),
    case(identification.equivalent_delay, "ll", raises=T, match=r"low_level must be a labkit.models.AlterLowLevel"),
    case(identification.equivalent_delay, LL, tau1=1.0, raises=V, match=r"tau1 must be <= 0.02 s, got 1.0"),
    case(_EST.brackets, "0.04", raises=T, match=r"value must be a number in s"),
    case(_EST.brackets, nan, raises=V, match=r"value must be finite \(a number in s\)"),
]

#: Callables that take arguments but can only be wrong in one way, with why.
ONE_KIND = {
    "labkit.kinematics.KinematicsRefused": "any text is a reason",
    "labkit.vision.target_symmetries": "takes a DotTarget, which has no bad values",
    "labkit.cli.main": "reports every failure as an exit status, never raises",
    "labkit.start.main": "likewise: status 2 for a usage error, 1 for a failed set-up",
    "labkit.lab.main": "replaces the process with JupyterLab; its arguments are lab.command's",
    "labkit.lab.command": "takes a list of options, any strings: only their type can be wrong",
    "labkit.report.format_text": "takes a Reproduction, which has no bad values",
    "labkit.report.as_json": "likewise",
    "labkit.report.check_figures_directory": "a path that cannot hold figures is a NotADirectoryError",
    "labkit.report.write_figures": "likewise, and its Reproduction has no bad values",
    "labkit.sim.SimResult.plot": "its options are axes, a title and matplotlib's own",
    "labkit.start.venv_python": "any path names a folder, existing or not",
    "labkit.bench.Measurement.note": "any text is a note",
    "labkit.alter.driver.InProcessLink": "takes an emulator: only its type can be wrong",
    "labkit.alter.arm.ModelArm": "takes a low level and limits: objects checked when they are made",
    "labkit.alter.limits.Limiter.begin_stop": "any text is a reason",
    "labkit.alter.serial_link.SerialLink.write": "any bytes go to the controller",
    "labkit.alter.driver.InProcessLink.tick": "its one argument is the driver's own callback",
    "labkit.alter.server.EmulatorProcess": "its options are emulate's, which refuses a bad one (an OSError here)",
    "labkit.alter.serial_link.SerialLink.tick": "likewise",
    "labkit.alter.commands.add_emulate": "argparse glue: registers the command's options",
    "labkit.alter.commands.add_run": "likewise",
    "labkit.alter.commands.emulate": "takes argparse's options, already typed; a bad value is a ValueError the CLI "
                                     "reports (test_alter_cli.py)",
    "labkit.alter.commands.run": "likewise",
    "labkit.alter.commands.describe_limits": "takes Limits, which have no bad values",
    "labkit.alter.commands.Progress": "any text is a label",
    "labkit.experiment.LoopRun.plot": "its options are axes and a simulation",
    "labkit.experiment.cycle_row": "takes a Cycle and two numbers, NaN among them",
    "labkit.alter.driver.InProcessLink.write": "any bytes go to the controller",
    "labkit.alter.driver.AlterDriver.step": "a bad command is rejected and flagged, never an error (test_alter_driver.py)",
    "labkit.alter.emulator.Emulator.exchange": "any bytes are taken: garbage is skipped, never refused",
    "labkit.recording.Recording": "made by load, which has checked what it holds",
    "labkit.recording.load": "a bad file is a RecordingError (a ValueError), case by case in test_recording.py",
    "labkit.recording.check_new": "a path that cannot take a recording is an OSError (test_experiment.py)",
    "labkit.recording.RecordingWriter.append": "tested in test_recording.py: it needs an open writer",
    "labkit.alter.protocol.crc16": "any bytes have a CRC",
    "labkit.alter.protocol.encode": "a Frame is checked when it is made",
    "labkit.alter.protocol.Parser.feed": "any bytes are fed: garbage is skipped, never refused",
    "labkit.alter.protocol.unpack": "a payload that does not fit its type is a ProtocolError (a ValueError)",
    "labkit.widgets.Controls": "takes a list of controls: only their type can be wrong",
    "labkit.bench.benchmark": "a decorator: its name is any string (registered twice: the decorator raises)",
}


@pytest.mark.parametrize("func, args, kwargs, raises, match", CASES)
def test_wrong_arguments_are_refused_by_name(func, args, kwargs, raises, match):
    with pytest.raises(raises, match=match) as info:
        func(*args, **kwargs)
    # exactly the class promised: a ValueError is not a TypeError's subclass, nor the reverse,
    # but an internal error of the same class (LinAlgError is a ValueError) must not pass
    assert type(info.value) in (TypeError, ValueError), type(info.value)


def _underlying(func):
    """The function object behind a bound method or class method (what the walk finds)."""
    if isinstance(func, type):
        return func
    return getattr(func, "__func__", func)


def test_every_public_callable_has_both_cases():
    covered: dict = {}
    for param in CASES:
        func, _, _, raises, _ = param.values
        covered.setdefault(_underlying(func), set()).add(raises)
    missing = []
    for name, obj in OBJECTS:
        if not _parameters(obj) or (inspect.isclass(obj) and _is_record(obj)):
            continue
        kinds = covered.get(_underlying(obj), set())
        if name in ONE_KIND:
            continue
        if kinds != {TypeError, ValueError}:
            missing.append(f"{name}: {sorted(k.__name__ for k in {TypeError, ValueError} - kinds)}")
    assert not missing, f"public callables of {MODULES} without both cases: {missing}"
