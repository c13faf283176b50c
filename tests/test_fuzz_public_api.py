"""Wrong and extreme arguments to labkit's public functions give only documented errors.

Each public function is driven by hypothesis with arguments that mix valid values
with strings, bools, ``None``, complex numbers, NaN, ±inf, zero, negatives, huge
numbers (1e308, 10**400), empty, ragged and mismatched arrays and arrays of the wrong
dtype. A call may return, or raise

* :class:`TypeError` or :class:`ValueError` from a ``raise`` statement in labkit
  (an error raised inside numpy, scipy, OpenCV or by Python itself, such as
  ``float() argument must be ...`` or ``unhashable type``, is a failure, and so is
  :class:`numpy.linalg.LinAlgError`, although it is a ValueError), or
* a documented domain error (``DOMAIN_ERRORS``).

Anything else fails the test: ``AssertionError``, ``IndexError``, ``ZeroDivisionError``,
``OverflowError``, ``KeyError``, ``AttributeError``, ``MemoryError``, a RuntimeWarning
(turned into an error here), a call that takes longer than ``SLOW`` seconds (work
that should have been bounded), and a result (a number, an array, a model) that is not
finite, unless the entry is in ``MAY_NOT_BE_FINITE``: a NaN model must be refused, not
computed.

The table ``ENTRIES`` lists ``(label, callable, {parameter: strategy of valid values})``;
each parameter gets either a valid value or a nasty one. Required parameters are always
passed, optional ones sometimes. To cover another module, append its entries.
"""

from __future__ import annotations

import inspect
import linecache
import math
import os
import time
import types
import warnings

import functools

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

import control  # noqa: E402

from labkit import analysis, batch, controllers, design, metrics, models, motion, params, plots, polynomials  # noqa: E402
from labkit import geometry, report, sim  # noqa: E402
from labkit.alter import protocol  # noqa: E402
from labkit import vision  # noqa: E402
from labkit.vision import moments  # noqa: E402
from labkit.vision.grid import homography_residual, lattice, match_rotation  # noqa: E402

#: Exceptions a call may raise besides labkit's own TypeError and ValueError.
DOMAIN_ERRORS = (vision.GridNotFound, polynomials.CommonFactorError, protocol.ProtocolError)
#: Longest a single call may take, s: far above any valid call here (the slowest, a
#: render of a small crop, takes tens of milliseconds).
SLOW = 10.0
#: Entries whose results may hold NaN or inf by design, as documented: no reference
#: point known, no homography found, a window whose weights sum to zero.
MAY_NOT_BE_FINITE = {"grid.match_rotation", "grid.homography_residual", "moments.moments_from_sums",
                     "moments.centroids_from_sums", "moments.spot_shape",
                     # inf is a documented answer: stable up to k_max, or a step that never settles
                     "analysis.ultimate_gain", "metrics.loop_ramp_metrics"}
#: Examples per entry: enough to reach every argument with each kind of nasty value
#: while the whole file runs in well under a minute.
EXAMPLES = int(os.environ.get("LABKIT_FUZZ_EXAMPLES", "60"))  # more for a deeper local run

LABKIT = os.path.dirname(os.path.abspath(models.__file__))

# --- nasty values ----------------------------------------------------------------------

NASTY_SCALARS = [
    math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, -1.0, -1e-300, 1e-300, 5e-324, 1e308, -1e308,
    10**30, -(10**30), 2**63, 2**64, 10**400, -(10**400), True, False, np.True_, None, 1j, 1 + 1j,
    complex(math.nan, 0), "", "1", "1.5", "nan", "dark", b"1", np.float64(math.nan), np.int64(-1),
    np.uint8(255), np.float32(1e38),
]
NASTY_CONTAINERS = [
    [], (), [[]], [[1, 2], [3]], [1, [2, 3]], {}, {"a": 1}, {1, 2}, [None], ["a", "b"], [True, False],
    [1j, 2], [math.nan, 1.0], [math.inf], [1e308, 1e308], [10**400], (1,), (1, 2, 3),
    np.array([]), np.array(["a"]), np.array([1 + 1j]), np.array([True]), np.zeros((0, 2)),
    np.zeros((0, 0)), np.zeros((3, 3, 3)), np.full(4, math.nan), np.array([1, 2], dtype=object),
    np.zeros((2, 2), dtype=np.uint8), np.eye(4), np.eye(3), np.zeros((4, 4)), np.full((4, 4), math.inf),
    np.ones((5, 2)) * 1e308, range(3), iter([1, 2]), object(), types.SimpleNamespace(),
]

NASTY = st.one_of(
    st.sampled_from(NASTY_SCALARS),
    st.sampled_from(NASTY_CONTAINERS),
    st.floats(),
    st.integers(),
    st.text(max_size=3),
    st.complex_numbers(),
    st.lists(st.floats(), max_size=5),
    st.lists(st.lists(st.floats(allow_nan=False, width=32), min_size=0, max_size=3), max_size=4),
    hnp.arrays(
        dtype=st.sampled_from([np.float64, np.float32, np.int64, np.uint8, np.bool_, np.complex128]),
        shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5),
    ),
)


def finite(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def float_arrays(shape, lo=-1.0, hi=1.0):
    return hnp.arrays(np.float64, shape, elements=finite(lo, hi))


# --- valid values ------------------------------------------------------------------------

LOW_LEVELS = [models.AlterLowLevel(), models.AlterLowLevel(delay=0.2), models.AlterLowLevel(delay=0.0)]
N = st.integers(3, 9)
POLY = st.lists(finite(-10, 10), min_size=1, max_size=5)
DEGREE = st.integers(0, 4)

PAL = vision.Camera.pal()
CAMERAS = [
    PAL.crop(330, 240, 110, 100),
    vision.Camera(300.0, 300.0, 59.5, 49.5, 120, 100, (-0.2, 0.05, 0.001, -0.001, 0.0)),
]
TARGETS = [vision.DotGrid(3, 3, 0.02, 0.01), vision.DotGrid.single_spot(),
           vision.DotTarget([[-0.02, 0.0], [0.0, 0.01], [0.02, -0.01]], [0.01, 0.015, 0.008])]
POSES = [vision.target_pose(1.5), vision.target_pose(1.5, 0.3, 0.2, 0.1, (0.002, -0.001))]
GENERATORS = [np.random.default_rng(0)]
TWIST = float_arrays(6, -0.2, 0.2)
POSE_OF = st.sampled_from(POSES)

_GRID_FRAME = vision.render(PAL, vision.DotGrid(), vision.target_pose(0.5, 0.2), rng=np.random.default_rng(1),
                            noise=2.0, blur=0.8)
IMAGES = [_GRID_FRAME.image, np.full((120, 160), 200, np.uint8)]
IMAGE = st.sampled_from(IMAGES)
GRID_POINTS = vision.detect_grid(_GRID_FRAME.image, (5, 5))
SPOTS = vision.detect_spots(_GRID_FRAME.image)
POINTS = st.sampled_from([GRID_POINTS, GRID_POINTS[::-1].copy(), GRID_POINTS[:20].copy()])
SHAPE = st.sampled_from([(5, 5), (4, 6), (2, 2)])
POLARITY = st.sampled_from(["dark", "bright"])

_FIG, _AX = plt.subplots()


@functools.wraps(plots.plot_multirate)
def _plot_and_close(*args, **kwargs):
    # Fresh axes and no figure left open: each example draws from scratch.
    try:
        return plots.plot_multirate(*args, **kwargs)
    finally:
        _AX.cla()
        for number in plt.get_fignums():
            if number != _FIG.number:
                plt.close(number)

_RUN = types.SimpleNamespace(
    t=np.linspace(0, 1, 11), x_o=np.ones(11), x_c=np.linspace(0, 1, 11), t1=np.linspace(0, 1, 6),
    x_c1=np.linspace(0, 1, 6), t2=np.linspace(0, 1, 3), x_c2=np.linspace(0, 1, 3), T1=0.028, n=5,
)

STEP = motion.Step(0.1, 0.2)
SAMPLES = motion.Samples([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
TRACKER = vision.GridTracker((5, 5))
SMALL_RADIUS = st.integers(1, 12)
CENTRES = st.sampled_from([np.array([[384, 288]]), np.array([[200, 150], [300, 250]])])
SUMS = float_arrays((3, 9), -1e3, 1e3)
WINDOWS = st.sampled_from([np.full((2, 9), 100, np.uint8)])

ENTRIES = [
    # models
    ("models.G_arm", models.G_arm, dict(tau1=finite(1e-4, 1.0), tau2=finite(1e-4, 1.0))),
    ("models.check_n", models.check_n, dict(n=N)),
    ("models.AlterLowLevel", models.AlterLowLevel,
     dict(T1=finite(0.005, 0.1), delay=finite(0.0, 0.2), tau1=finite(1e-4, 0.05), tau2=finite(1e-4, 0.05))),
    ("AlterLowLevel.arm_step", models.AlterLowLevel().arm_step,
     dict(tau=st.one_of(finite(0, 0.1), st.lists(finite(0, 0.1), min_size=1, max_size=4)))),
    ("AlterLowLevel.lifted", models.AlterLowLevel().lifted, dict(n=N)),
    ("AlterLowLevel.resampled", models.AlterLowLevel().resampled, dict(n=N)),
    ("models.reduced_plant", models.reduced_plant,
     dict(n=N, exact=st.booleans(), low_level=st.sampled_from([None] + LOW_LEVELS), minimal=st.booleans())),
    ("models.design_plant", models.design_plant,
     dict(n=N, exact=st.booleans(), lens_gain_ratio=finite(0.1, 10), low_level=st.sampled_from([None] + LOW_LEVELS),
          minimal=st.booleans())),
    # motion
    ("motion.Step", motion.Step, dict(amplitude=finite(-1, 1), t0=finite(-1, 1))),
    ("motion.Ramp", motion.Ramp, dict(slope=finite(-1, 1), t0=finite(-1, 1))),
    ("motion.Sinusoid", motion.Sinusoid, dict(amplitude=finite(-1, 1), frequency=finite(0, 10), t0=finite(-1, 1))),
    ("motion.Samples", motion.Samples,
     dict(t=st.sampled_from([[0.0, 1.0], [0, 1, 2]]), x=st.sampled_from([[0.0, 1.0], [1, 2, 3]]))),
    ("motion.as_motion", motion.as_motion,
     dict(x_o=st.one_of(finite(-1, 1), st.just(STEP), st.just(([0.0, 1.0], [0.0, 1.0]))))),
    ("Step.__call__", STEP.__call__, dict(t=st.one_of(finite(-5, 5), st.lists(finite(-5, 5), max_size=4)))),
    ("Ramp.__call__", motion.Ramp(0.1).__call__, dict(t=finite(-5, 5))),
    ("Sinusoid.__call__", motion.Sinusoid().__call__, dict(t=finite(-5, 5))),
    ("Samples.__call__", SAMPLES.__call__, dict(t=st.lists(finite(-5, 5), max_size=4))),
    # polynomials
    ("polynomials.as_poly", polynomials.as_poly, dict(p=POLY, name=st.just("p"))),
    ("polynomials.poly_from_roots", polynomials.poly_from_roots,
     dict(roots=st.lists(finite(-2, 2), max_size=4))),
    ("polynomials.sylvester_matrix", polynomials.sylvester_matrix, dict(a=POLY, b=POLY, deg_x=DEGREE, deg_y=DEGREE)),
    ("polynomials.loop_polynomial", polynomials.loop_polynomial,
     dict(num_c=POLY, den_c=POLY, num_p=POLY, den_p=POLY, gain=finite(-10, 10))),
    ("polynomials.spectral_radius", polynomials.spectral_radius, dict(poly=POLY)),
    ("polynomials.common_roots", polynomials.common_roots, dict(a=POLY, b=POLY, rtol=finite(0, 1e-3))),
    ("polynomials.solve_diophantine", polynomials.solve_diophantine,
     dict(a=st.just([1.0, -1.0, 0.0, 0.0]), b=st.just([4.0, 1.0]), c=POLY, deg_x=DEGREE, deg_y=DEGREE)),
    # params, plots
    ("params.Constant", params.Constant,
     dict(value=finite(-1, 1), unit=st.just("s"), source=st.just("§1"), description=st.just("a constant"))),
    ("plots.plot_multirate", _plot_and_close,
     dict(result=st.just(_RUN), ax=st.sampled_from([None, _AX]), title=st.sampled_from([None, "a title"]),
          show_object=st.booleans())),
    # vision: camera, target, poses
    ("vision.Camera", vision.Camera,
     dict(fx=finite(100, 2000), fy=finite(100, 2000), cx=finite(0, 700), cy=finite(0, 500),
          width=st.integers(1, 2000), height=st.integers(1, 2000), dist=st.sampled_from([(0, 0, 0, 0), (0.1,) * 5]))),
    ("Camera.pal", vision.Camera.pal, dict(focal_length=finite(1e-3, 0.1), dist=st.just((0.0,) * 5))),
    ("Camera.from_opencv", vision.Camera.from_opencv,
     dict(camera_matrix=st.just(PAL.K), dist_coeffs=st.just(np.zeros(5)), image_size=st.just((768, 576)))),
    ("Camera.crop", PAL.crop,
     dict(x0=st.integers(0, 700), y0=st.integers(0, 500), width=st.integers(1, 100), height=st.integers(1, 100))),
    ("Camera.distort", CAMERAS[1].distort, dict(normalised=float_arrays((3, 2), -0.5, 0.5))),
    ("Camera.project", CAMERAS[1].project, dict(points_camera=float_arrays((3, 3), 0.1, 1.0))),
    ("Camera.project_object", PAL.project_object,
     dict(points_object=float_arrays((3, 3), -0.05, 0.05), cam_H_obj=POSE_OF)),
    ("Camera.world_to_screen", PAL.world_to_screen,
     dict(points_world=float_arrays((3, 3), -0.05, 0.05), world_H_cam=POSE_OF)),
    ("Camera.undistort_pixels", CAMERAS[1].undistort_pixels, dict(pixels=float_arrays((3, 2), 0, 100))),
    ("Camera.lens_gain", PAL.lens_gain, dict(depth=finite(0.1, 10))),
    ("vision.DotGrid", vision.DotGrid,
     dict(rows=st.integers(1, 6), cols=st.integers(1, 6), spacing=finite(0.03, 0.05), diameter=finite(0.005, 0.02))),
    ("DotGrid.single_spot", vision.DotGrid.single_spot, dict(diameter=finite(0.001, 0.05))),
    ("DotGrid.boundaries", vision.DotGrid().boundaries, dict(samples=st.integers(3, 64))),
    ("vision.DotTarget", vision.DotTarget,
     dict(positions=float_arrays((4, 2), -0.1, 0.1), diameters=st.one_of(finite(0.001, 0.05), float_arrays(4, 0.001, 0.05)))),
    ("DotTarget.four_dots", vision.DotTarget.four_dots, dict(side=finite(0.01, 0.5), diameter=finite(0.001, 0.05))),
    ("DotTarget.square_ring", vision.DotTarget.square_ring,
     dict(side=st.integers(2, 8), spacing=finite(0.01, 0.05), diameter=finite(0.001, 0.02))),
    ("DotTarget.marked_grid", vision.DotTarget.marked_grid,
     dict(rows=st.integers(1, 6), cols=st.integers(1, 6), marks=st.just(((0, 0),)), mark_diameter=finite(0.005, 0.03))),
    ("vision.target_symmetries", vision.target_symmetries, dict(target=st.sampled_from(TARGETS))),
    ("vision.target_pose", vision.target_pose,
     dict(distance=finite(0.1, 2), tilt=finite(-1, 1), tilt_axis=finite(-3, 3), roll=finite(-3, 3),
          offset=st.tuples(finite(-0.1, 0.1), finite(-0.1, 0.1)))),
    ("vision.random_target_pose", vision.random_target_pose,
     dict(rng=st.sampled_from(GENERATORS), distance=finite(0.1, 2), max_tilt=finite(0, 1), max_offset=finite(0, 0.1))),
    ("vision.tilt_of", vision.tilt_of, dict(cam_H_obj=POSE_OF)),
    ("vision.twist_motion", vision.twist_motion, dict(cam_H_obj=POSE_OF, velocity=TWIST, dt=finite(-0.1, 0.1))),
    # vision: rendering, exposure, centre correction
    ("vision.render", vision.render,
     dict(camera=st.sampled_from(CAMERAS), target=st.sampled_from(TARGETS), pose=POSE_OF,
          rng=st.sampled_from([None] + GENERATORS), noise=finite(0, 5), blur=finite(0, 2), white=finite(150, 255),
          black=finite(0, 100), polarity=POLARITY, illumination=st.tuples(finite(-0.5, 0.5), finite(-0.5, 0.5)),
          velocity=st.one_of(st.none(), TWIST), exposure=finite(0, 0.01), supersample=st.integers(1, 4))),
    ("vision.spot_coverage", vision.spot_coverage,
     dict(camera=st.sampled_from(CAMERAS), target=st.sampled_from(TARGETS), pose=POSE_OF,
          supersample=st.integers(1, 4))),
    ("vision.crop_to_target", vision.crop_to_target,
     dict(camera=st.just(PAL), target=st.sampled_from(TARGETS), pose=POSE_OF, margin=st.integers(0, 30))),
    ("vision.image_velocity", vision.image_velocity,
     dict(camera=st.sampled_from(CAMERAS), target=st.sampled_from(TARGETS), cam_H_obj=POSE_OF, velocity=TWIST,
          dt=finite(1e-5, 1e-3))),
    ("vision.exposure_shift", vision.exposure_shift,
     dict(camera=st.sampled_from(CAMERAS), target=st.sampled_from(TARGETS), cam_H_obj=POSE_OF, velocity=TWIST,
          exposure=finite(0, 0.01), samples=st.integers(1, 16))),
    ("vision.compensate_exposure", vision.compensate_exposure,
     dict(centroids=float_arrays((3, 2), 0, 100), image_velocity=float_arrays(2, -10, 10),
          exposure=finite(0, 0.01))),
    ("vision.projected_spot_centroids", vision.projected_spot_centroids,
     dict(camera=st.sampled_from(CAMERAS), target=st.sampled_from(TARGETS), cam_H_obj=POSE_OF)),
    ("vision.projected_centre_bias", vision.projected_centre_bias,
     dict(camera=st.sampled_from(CAMERAS), target=st.sampled_from(TARGETS), cam_H_obj=POSE_OF)),
    ("vision.correct_centroids", vision.correct_centroids,
     dict(centroids=float_arrays((9, 2), 0, 100), camera=st.sampled_from(CAMERAS), target=st.just(TARGETS[0]),
          cam_H_obj=POSE_OF)),
    # vision: detection, tracking, moments
    ("vision.detect_spots", vision.detect_spots,
     dict(image=IMAGE, polarity=POLARITY, downsample=st.sampled_from([1, 2, 4]), min_area=finite(0, 50),
          max_area=st.one_of(st.none(), finite(100, 1e5)), min_roundness=finite(0, 1), margin=finite(0, 5),
          threshold=st.sampled_from(["local", "global"]))),
    ("Spots.take", SPOTS.take,
     dict(index=st.one_of(st.just(np.arange(3)), st.just(np.ones(len(SPOTS), bool))))),
    ("vision.detect_grid", vision.detect_grid,
     dict(image=IMAGE, shape=SHAPE, polarity=POLARITY, reference=st.one_of(st.none(), st.just(GRID_POINTS)),
          downsample=st.sampled_from([2, 4]), margin=finite(0, 5))),
    ("vision.grid_spots", vision.grid_spots,
     dict(image=IMAGE, shape=SHAPE, polarity=POLARITY, reference=st.one_of(st.none(), st.just(GRID_POINTS)),
          min_area=finite(0, 50), bogus_option=st.just(1))),
    ("vision.detect_target", vision.detect_target,
     dict(image=IMAGE, target=st.sampled_from([vision.DotTarget.square_ring(), vision.DotTarget.marked_grid(),
                                               vision.DotGrid()]),
          polarity=POLARITY, reference=st.one_of(st.none(), st.just(GRID_POINTS)), downsample=st.sampled_from([2, 4]))),
    ("vision.target_spots", vision.target_spots,
     dict(image=IMAGE, target=st.sampled_from([vision.DotTarget.four_dots(), vision.DotTarget.marked_grid()]),
          polarity=POLARITY, min_area=finite(0, 50))),
    ("vision.order_grid", vision.order_grid,
     dict(points=POINTS, shape=SHAPE, reference=st.one_of(st.none(), st.just(GRID_POINTS)))),
    ("vision.grid_rotations", vision.grid_rotations, dict(shape=SHAPE)),
    ("grid.match_rotation", match_rotation, dict(points=st.just(GRID_POINTS), reference=POINTS, shape=SHAPE)),
    ("grid.homography_residual", homography_residual, dict(src=POINTS, dst=st.just(lattice(5, 5)))),
    ("grid.lattice", lattice, dict(rows=st.integers(1, 6), cols=st.integers(1, 6))),
    ("vision.GridTracker", vision.GridTracker,
     dict(shape=SHAPE, polarity=POLARITY, margin=finite(0.5, 10), predict=st.booleans(),
          downsample=st.sampled_from([2, 4]))),
    ("GridTracker.update", TRACKER.update, dict(image=IMAGE)),
    ("moments.half_size", moments.half_size, dict(radius=SMALL_RADIUS)),
    ("moments.moment_matrix", moments.moment_matrix,
     dict(radius=SMALL_RADIUS, dark=st.booleans(), step=st.integers(1, 3))),
    ("moments.gather", moments.gather,
     dict(image=st.just(_GRID_FRAME.image), centres=CENTRES, radius=SMALL_RADIUS, step=st.integers(1, 3))),
    ("moments.window_moments", moments.window_moments,
     dict(image=st.just(_GRID_FRAME.image), centres=CENTRES, radius=SMALL_RADIUS, dark=st.booleans())),
    ("moments.ellipse_moments", moments.ellipse_moments,
     dict(image=st.just(_GRID_FRAME.image), centre=st.just((384.2, 288.7)), semi_major=finite(3, 12),
          semi_minor=finite(2, 3), angle=finite(-3, 3), dark=st.booleans())),
    ("moments.moments_from_sums", moments.moments_from_sums,
     dict(S=SUMS, centres=st.just(np.zeros((3, 2), np.intp)))),
    ("moments.centroids_from_sums", moments.centroids_from_sums,
     dict(S=SUMS, centres=st.just(np.zeros((3, 2), np.intp)))),
    ("moments.spot_shape", moments.spot_shape, dict(cov=float_arrays((3, 3), 0.5, 5))),
    ("moments.plateau_level", moments.plateau_level,
     dict(background=float_arrays(3, 100, 200), contrast=float_arrays(3, 10, 100), dark=st.booleans())),
    ("moments.clip_to_plateau", moments.clip_to_plateau,
     dict(windows=WINDOWS, level=st.just(np.array([50, 150], np.uint8)), dark=st.booleans())),
]

# --- the loop: controllers, analysis, design, simulators, metrics, report ----------------

_P = models.design_plant(5)
_G = models.reduced_plant(5)
_T = control.tf([0.5], [1, -0.5], 0.14)
PLANTS = st.sampled_from([_P, _G, _T])
CONTROLLERS = st.sampled_from([
    0.05, controllers.proportional(0.05), controllers.DifferenceEquation([0.12, -0.06], [0.4], 0.14),
    controllers.PID(0.1, 0.01, 0.005, 0.14), controllers.SmithPredictor(0.1, _G, 1), _T,
])
LINEAR = st.sampled_from([0.05, controllers.proportional(0.08), controllers.PID(0.1, 0.01, 0.0, 0.14)])
GAINS = st.lists(finite(0.0, 0.3), min_size=1, max_size=4)
_BATCH = batch.simulate_batch(0.05, [0.05, 0.08], duration=1.0)
_SWEEP = design.sweep_proportional(_P, gains=[0.03, 0.05, 0.07])

ENTRIES += [
    ("controllers.DifferenceEquation", controllers.DifferenceEquation,
     dict(b=st.lists(finite(-1, 1), min_size=1, max_size=4), a=st.lists(finite(-1, 1), max_size=3),
          dt=finite(0.01, 1))),
    ("DifferenceEquation.from_tf", controllers.DifferenceEquation.from_tf, dict(tf=PLANTS)),
    ("DifferenceEquation.step", controllers.DifferenceEquation([0.1, 0.05], [0.5]).step, dict(error=finite(-1, 1))),
    ("controllers.proportional", controllers.proportional, dict(K=finite(-1, 1), dt=finite(0.01, 1))),
    ("controllers.as_controller", controllers.as_controller, dict(controller=CONTROLLERS, dt=st.just(0.14))),
    ("controllers.retimed", controllers.retimed, dict(controller=LINEAR, dt=finite(0.01, 1))),
    ("controllers.SmithPredictor", controllers.SmithPredictor,
     dict(primary=LINEAR, model=st.just(_G), delay=st.integers(1, 5))),
    ("SmithPredictor.step", controllers.SmithPredictor(0.1, _G, 1).step, dict(error=finite(-1, 1))),
    ("controllers.PID", controllers.PID,
     dict(Kp=finite(-1, 1), Ki=finite(-1, 1), Kd=finite(-1, 1), dt=finite(0.01, 1), Tf=finite(0, 1),
          u_min=st.one_of(st.none(), finite(-1, -0.1)), u_max=st.one_of(st.none(), finite(0.1, 1)))),
    ("PID.step", controllers.PID(0.1, 0.1, 0.01, u_max=0.5).step, dict(error=finite(-1, 1))),
    ("analysis.closed_loop", analysis.closed_loop, dict(controller=CONTROLLERS, plant=PLANTS)),
    ("analysis.characteristic_polynomial", analysis.characteristic_polynomial,
     dict(controller=CONTROLLERS, plant=PLANTS)),
    ("analysis.ultimate_gain", analysis.ultimate_gain, dict(plant=PLANTS, k_max=finite(0.01, 1e6))),
    ("analysis.is_stable", analysis.is_stable, dict(T=PLANTS)),
    ("analysis.radius_is_stable", analysis.radius_is_stable, dict(rho=finite(0, 2))),
    ("design.sweep_proportional", design.sweep_proportional,
     dict(plant=PLANTS, gains=st.one_of(st.none(), GAINS), max_overshoot=finite(0, 10))),
    ("design.best_proportional_gain", design.best_proportional_gain,
     dict(plant=PLANTS, criterion=st.sampled_from(sorted(design.CRITERIA)), gains=st.one_of(st.none(), GAINS),
          max_overshoot=finite(0, 10))),
    ("GainSweep.best", _SWEEP.best,
     dict(criterion=st.sampled_from(sorted(design.CRITERIA)), max_overshoot=finite(0, 50))),
    ("design.pole_placement", design.pole_placement,
     dict(plant=PLANTS, poles=st.lists(finite(-0.9, 0.9), min_size=1, max_size=7), integral=st.booleans())),
    ("design.tune_pid", design.tune_pid,
     dict(plant=st.just(_G), Kp=st.lists(finite(0.05, 0.3), min_size=1, max_size=3),
          Ki=st.lists(finite(0, 0.05), min_size=1, max_size=2), Kd=st.lists(finite(0, 0.02), min_size=1, max_size=2),
          Tf=finite(0, 0.1), max_overshoot=finite(0, 10))),
    ("sim.simulate", sim.simulate,
     dict(x_o=st.one_of(finite(-0.1, 0.1), st.just(STEP)), controller=CONTROLLERS, n=st.just(5),
          duration=finite(0.1, 3), lens_gain=finite(100, 5000), lens_gain_estimate=finite(100, 5000),
          desired=finite(-0.1, 0.1), speed_limit=st.one_of(st.none(), finite(0.01, 1)),
          noise_px=st.just(0.0), points_per_tick=st.integers(1, 50), divergence_bound=finite(1, 1e6))),
    ("sim.open_loop", sim.open_loop,
     dict(increment=finite(-0.01, 0.01), n=N, duration=finite(0.1, 3), points_per_tick=st.integers(1, 50))),
    ("batch.simulate_batch", batch.simulate_batch,
     dict(x_o=finite(-0.1, 0.1), controllers=st.one_of(GAINS, st.just([controllers.proportional(0.05)])),
          n=st.just(5), duration=finite(0.1, 3), lens_gain=finite(100, 5000), delay=finite(0, 0.1),
          speed_limit=st.one_of(st.none(), finite(0.01, 1)), divergence_bound=finite(1, 1e6))),
    ("batch.controller_coefficients", batch.controller_coefficients,
     dict(controllers=st.one_of(GAINS, st.just([controllers.proportional(0.05)])), size=st.integers(1, 4))),
    ("BatchResult.camera", _BATCH.camera, dict(i=st.integers(0, 1))),
    ("BatchResult.final_error", _BATCH.final_error, dict(reference=finite(-1, 1))),
    ("metrics.step_metrics", metrics.step_metrics,
     dict(t=st.just(np.arange(5.0)), y=st.just(np.array([0, 0.5, 0.9, 1.0, 1.0])), amplitude=finite(0.1, 2),
          tail=finite(0.05, 0.9))),
    ("metrics.ramp_metrics", metrics.ramp_metrics,
     dict(t=st.just(np.arange(5.0)), y=st.just(np.arange(5.0) * 0.9), slope=finite(-1, 1), tail=finite(0.05, 0.9))),
    ("metrics.loop_step_metrics", metrics.loop_step_metrics,
     dict(T=st.just(_T), amplitude=finite(-1, 1), duration=st.one_of(st.none(), finite(1, 10)))),
    ("metrics.loop_ramp_metrics", metrics.loop_ramp_metrics,
     dict(T=st.just(_T), slope=finite(-1, 1), duration=st.one_of(st.none(), finite(1, 10)))),
    ("report.check_figures_directory", report.check_figures_directory, dict(directory=st.just("figures"))),
]


# --- the ALTER link's wire protocol -----------------------------------------------------

_FRAMES = st.builds(protocol.Frame, st.sampled_from(list(protocol.MessageType)), st.integers(0, 255),
                    st.binary(max_size=60))
ENTRIES += [
    ("protocol.crc16", protocol.crc16, dict(data=st.binary(max_size=64))),
    ("protocol.Frame", protocol.Frame,
     dict(type=st.sampled_from(list(protocol.MessageType)), seq=st.integers(0, 255), payload=st.binary(max_size=64))),
    ("protocol.encode", protocol.encode, dict(frame=_FRAMES)),
    ("Parser.feed", protocol.Parser().feed, dict(data=st.binary(max_size=200))),
    ("protocol.unpack", protocol.unpack, dict(frame=_FRAMES)),
    ("protocol.pack", protocol.pack,
     dict(message=st.sampled_from([protocol.Stop(), protocol.Nak(1, 2), protocol.Correction([0.0] * 6)]),
          seq=st.integers(0, 255))),
    ("protocol.Correction", protocol.Correction, dict(delta=st.lists(finite(-1, 1), min_size=6, max_size=6))),
    ("protocol.Ack", protocol.Ack,
     dict(acked=st.integers(0, 255), position=st.lists(finite(-1, 1), min_size=6, max_size=6))),
    ("protocol.Start", protocol.Start, dict(period=finite(1e-3, 1))),
    ("protocol.Fault", protocol.Fault, dict(code=st.integers(0, 255), text=st.text(max_size=20))),
]

_POSE_VECTOR = st.lists(finite(-3, 3), min_size=6, max_size=6)
ENTRIES += [
    ("geometry.as_transform", geometry.as_transform, dict(name=st.just("H"), value=POSE_OF)),
    ("geometry.transform", geometry.transform,
     dict(rotation=st.one_of(st.none(), st.just(np.eye(3))), translation=float_arrays(3))),
    ("geometry.inverse", geometry.inverse, dict(H=POSE_OF)),
    ("geometry.compose", geometry.compose, dict()),
    ("geometry.apply", geometry.apply, dict(H=POSE_OF, points=float_arrays((4, 3)))),
    ("geometry.pose_vector", geometry.pose_vector, dict(H=POSE_OF)),
    ("geometry.from_pose_vector", geometry.from_pose_vector, dict(p=_POSE_VECTOR)),
    ("geometry.rpy", geometry.rpy, dict(H=POSE_OF)),
    ("geometry.difference", geometry.difference, dict(H=POSE_OF, desired=POSE_OF)),
    ("geometry.transform_error", geometry.transform_error, dict(H=POSE_OF, reference=POSE_OF)),
    ("geometry.average", geometry.average,
     dict(transforms=st.lists(POSE_OF, min_size=1, max_size=4), weights=st.none())),
]

_SMALL_GRID = vision.DotGrid(3, 3, 0.02, 0.01)
_TEMPLATE_VIEWS = [PAL.project_object(_SMALL_GRID.centres(), random_pose)
                   for random_pose in (vision.target_pose(0.4, 0.4, a, 0.3 * a, (0.01, -0.01)) for a in range(4))]
ENTRIES += [
    ("vision.calibrate_template", vision.calibrate_template,
     dict(views=st.just(_TEMPLATE_VIEWS), target=st.sampled_from([_SMALL_GRID, vision.DotGrid()]),
          camera=st.sampled_from([PAL, *CAMERAS]), intrinsics=st.booleans(), planar=st.booleans(),
          loss=st.sampled_from(["linear", "soft_l1", "cauchy"]), loss_scale=finite(0.1, 10))),
]

from labkit.vision import hand_eye  # noqa: E402

_STATIONS = hand_eye.hand_eye_stations(np.random.default_rng(0), POSES[1], np.eye(4), 5)
_W, _C = st.just(_STATIONS.world_H_gripper), st.just(_STATIONS.cam_H_target)
ENTRIES += [
    ("hand_eye.calibrate_hand_eye", hand_eye.calibrate_hand_eye,
     dict(world_H_gripper=_W, cam_H_target=_C, method=st.sampled_from(sorted(hand_eye.METHODS)))),
    ("hand_eye.compare_hand_eye", hand_eye.compare_hand_eye, dict(world_H_gripper=_W, cam_H_target=_C)),
    ("hand_eye.hand_eye_stations", hand_eye.hand_eye_stations,
     dict(rng=st.sampled_from(GENERATORS), cam_H_gripper=POSE_OF, world_H_target=POSE_OF, n=st.integers(3, 12),
          distance=finite(0.1, 1.0), max_angle=finite(0.3, 1.0), max_offset=finite(0.0, 0.05))),
    ("HandEyeComparison.table", hand_eye.compare_hand_eye(_STATIONS.world_H_gripper, _STATIONS.cam_H_target).table,
     dict(reference=st.one_of(st.none(), POSE_OF))),
]

from labkit import ibvs  # noqa: E402

_FEATURES = float_arrays((5, 2), -0.5, 0.5)
_DEPTHS = st.one_of(finite(0.1, 5.0), float_arrays(5, 0.1, 5.0))
ENTRIES += [
    ("ibvs.features", ibvs.features,
     dict(pixels=float_arrays((5, 2), 0.0, 700.0), camera=st.sampled_from([PAL, *CAMERAS]))),
    ("ibvs.interaction_matrix", ibvs.interaction_matrix, dict(features=_FEATURES, depths=_DEPTHS)),
    ("ibvs.camera_motion", ibvs.camera_motion,
     dict(features=_FEATURES, desired=_FEATURES, depths=_DEPTHS, desired_depths=st.one_of(st.none(), _DEPTHS),
          interaction=st.sampled_from(ibvs.INTERACTIONS))),
    ("ibvs.target_features", ibvs.target_features, dict(cam_H_obj=POSE_OF, target=st.sampled_from(TARGETS))),
    ("ibvs.target_depths", ibvs.target_depths, dict(cam_H_obj=POSE_OF, target=st.sampled_from(TARGETS))),
]

from labkit import arm_plot  # noqa: E402
from labkit.kinematics import Puma560  # noqa: E402

_FIG3D = plt.figure()
_AX3D = _FIG3D.add_subplot(projection="3d")


def _drawn_and_closed(draw):
    @functools.wraps(draw)
    def call(*args, **kwargs):
        # Fresh 3-D axes and no figure left open, as _plot_and_close.
        try:
            return draw(*args, **kwargs)
        finally:
            _AX3D.cla()
            for number in plt.get_fignums():
                if number not in (_FIG.number, _FIG3D.number):
                    plt.close(number)
    return call


_READY = Puma560().ready
_JOINTS = st.one_of(st.just(_READY), float_arrays(6, -3, 3))
_HAND_EYE = st.sampled_from([np.eye(4), geometry.from_pose_vector([0.02, -0.07, 0.03, 0.1, -0.2, 1.5])])
_SCENE = st.tuples(POSE_OF, st.sampled_from([vision.DotGrid(), vision.DotTarget.four_dots()]))
ENTRIES += [
    ("arm_plot.draw_arm", _drawn_and_closed(arm_plot.draw_arm),
     dict(q=_JOINTS, ax=st.sampled_from([None, _AX3D]), camera=_HAND_EYE, target=_SCENE,
          label=st.sampled_from(["arm", None]), color=st.sampled_from(["C1", "0.3", (0.2, 0.4, 0.6)]),
          alpha=finite(0, 1), frame_size=finite(0.01, 0.5))),
    ("arm_plot.draw_run", _drawn_and_closed(arm_plot.draw_run),
     dict(q_start=_JOINTS, q_end=_JOINTS, ax=st.sampled_from([None, _AX3D]), camera=_HAND_EYE, target=_SCENE,
          title=st.sampled_from(["a run", None]), labels=st.just(("start", "end")), color=st.just("C2"),
          frame_size=finite(0.01, 0.5))),
]


from labkit import pbvs, servo  # noqa: E402

_SERVO_POSE = vision.target_pose(0.5)
_SERVOS = {law: servo.Servo(_SERVO_POSE, 0.05, law=law) for law in servo.LAWS}
_SERVO_POINTS = st.one_of(
    st.sampled_from([PAL.project_object(vision.DotGrid().centres(), vision.target_pose(0.5, 0.1)), GRID_POINTS]),
    float_arrays((25, 2), 0.0, 700.0))
_RUN_POSES = st.sampled_from([_SERVO_POSE, geometry.from_pose_vector([0.01, 0.0, 0.02, 0.05, 0.0, 0.1]) @ _SERVO_POSE])
ENTRIES += [
    ("servo.Servo.error", _SERVOS["position"].error, dict(points=_SERVO_POINTS, world_H_gripper=POSE_OF)),
    ("servo.Servo.error[image]", _SERVOS["image"].error, dict(points=_SERVO_POINTS, world_H_gripper=POSE_OF)),
    ("servo.Servo.step", _SERVOS["position"].step, dict(error=float_arrays(6, -0.1, 0.1))),
    ("servo.Servo.reset", servo.Servo(_SERVO_POSE, 0.05).reset, dict(axes_start=POSE_OF)),
    ("pbvs.simulate", pbvs.simulate,
     dict(start=_RUN_POSES, desired=st.just(_SERVO_POSE), controller=st.sampled_from([0.05, 0.1]),
          n=st.integers(1, 9), duration=finite(0.03, 0.3), law=st.sampled_from(servo.LAWS),
          noise_px=finite(0.0, 1.0), rng=st.sampled_from(GENERATORS), exposure=finite(0.0, 0.01),
          kinematics_check=st.booleans(), speed_limit=finite(0.01, 1.0))),
]

def _parameters(func):
    """Required and optional parameter names of ``func`` (keyword-passable ones)."""
    required, optional = [], []
    for p in inspect.signature(func).parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        (required if p.default is p.empty else optional).append(p.name)
    return required, optional


def _arguments(func, valid: dict):
    required, _ = _parameters(func)
    value = {k: st.one_of(v, NASTY) for k, v in valid.items()}
    return st.fixed_dictionaries({k: value[k] for k in valid if k in required},
                                 optional={k: value[k] for k in valid if k not in required})


def _raised_by_labkit(exc: BaseException) -> bool:
    """Whether ``exc`` comes from a ``raise`` statement in labkit's own source."""
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    path = os.path.abspath(tb.tb_frame.f_code.co_filename)
    if not path.startswith(LABKIT + os.sep):
        return False
    return linecache.getline(path, tb.tb_lineno).lstrip().startswith("raise")


def _not_finite(result) -> bool:
    """Whether a returned number, array, tuple of them or model holds NaN or inf."""
    if isinstance(result, models.AlterLowLevel):
        return _not_finite(result.matrices)
    if isinstance(result, control.TransferFunction):
        return _not_finite((np.asarray(result.num[0][0]), np.asarray(result.den[0][0])))
    if isinstance(result, control.StateSpace):
        return _not_finite((result.A, result.B, result.C, result.D))
    if isinstance(result, (tuple, list)):
        return any(_not_finite(r) for r in result)
    if isinstance(result, (float, np.floating)):
        return not math.isfinite(result)
    if isinstance(result, np.ndarray) and np.issubdtype(result.dtype, np.inexact):
        return not np.isfinite(result).all()
    return False


def check_call(label, func, kwargs):
    """Call ``func(**kwargs)``; fail unless it returns or raises a documented error."""
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            result = func(**kwargs)
            if label not in MAY_NOT_BE_FINITE:
                assert not _not_finite(result), f"{label}({kwargs!r}) returned a result that is not finite"
        except DOMAIN_ERRORS:
            pass
        except (TypeError, ValueError) as exc:
            if isinstance(exc, np.linalg.LinAlgError) or not _raised_by_labkit(exc):
                raise AssertionError(f"{label}({kwargs!r}) raised an internal {type(exc).__name__}: {exc}") from exc
            assert str(exc), f"{label}: an empty message"
    elapsed = time.perf_counter() - start
    assert elapsed < SLOW, f"{label}({kwargs!r}) took {elapsed:.1f} s"


@pytest.mark.parametrize("label, func, valid", ENTRIES, ids=[e[0] for e in ENTRIES])
def test_only_documented_errors(label, func, valid):
    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(_arguments(func, valid))
    def run(kwargs):
        check_call(label, func, kwargs)

    run()


def test_every_entry_names_real_parameters():
    # A typo in the table would test nothing.
    for label, func, valid in ENTRIES:
        names = inspect.signature(func).parameters
        takes_options = any(p.kind is p.VAR_KEYWORD for p in names.values())
        unknown = set(valid) - set(names)
        assert takes_options or not unknown, f"{label}: no parameters {sorted(unknown)}"
