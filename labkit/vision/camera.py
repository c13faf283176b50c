"""The camera: a pinhole with lens distortion in OpenCV's model.

Pixel coordinates ``(u, v)`` follow OpenCV: ``u`` to the right, ``v`` down, the centre
of the top-left pixel at ``(0, 0)``. The camera frame has ``x`` right, ``y`` down and
``z`` along the optical axis, in metres. A pose ``cam_H_obj`` is a 4×4 homogeneous
transform taking object coordinates to camera coordinates (the paper's ᶜH_o).

The distortion coefficients are OpenCV's, in OpenCV's order, so the output of
``cv2.calibrateCamera`` plugs straight in::

    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(...)
    camera = Camera.from_opencv(K, dist, image_size=(width, height))

Projection is written here in numpy (vectorised, also used by the renderer) and checked
against ``cv2.projectPoints`` in the tests; the inverse (pixels to rays) uses
``cv2.undistortPoints``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from labkit import _checks
from labkit._checks import number
from labkit.vision import _lens

__all__ = ["Camera", "PAL_WIDTH", "PAL_HEIGHT", "PIXEL_PITCH", "DEFAULT_FOCAL_LENGTH", "MAX_IMAGE_SIDE",
           "MAX_FOCAL_LENGTH"]

#: Image width, px. A PAL CCD digitised with square pixels gives 768×576; the paper's
#: camera is a Pulnix CCD (§5) but its resolution is not stated: an assumption.
PAL_WIDTH = 768
#: Image height, px (see :data:`PAL_WIDTH`).
PAL_HEIGHT = 576
#: Pixel pitch, m: a 1/2-inch CCD (6.4 mm wide) over 768 columns. Assumed, not in the paper.
PIXEL_PITCH = 6.4e-3 / PAL_WIDTH
#: Focal length of the default lens, m. An 8 mm lens, common on 1/2-inch CCDs; assumed,
#: not in the paper.
DEFAULT_FOCAL_LENGTH = 8e-3
#: Largest image width or height, px: four times the widest sensors made (about
#: 16 000 px), and within OpenCV's 32-bit sizes.
MAX_IMAGE_SIDE = 2**16
#: Longest focal length :meth:`Camera.pal` accepts, m: twice the longest lenses made.
MAX_FOCAL_LENGTH = 10.0

# OpenCV accepts 4, 5, 8, 12 or 14 coefficients; the last two forms (thin prism, tilted
# sensor) are not modelled here, so a calibration with those flags is refused, not
# silently truncated.
_SUPPORTED_DIST_LENGTHS = (4, 5, 8)


def _as_points(points, dim: int, name: str, unit: str = "px") -> np.ndarray:
    return _checks.points(name, points, dim=dim, unit=unit, single=True)


def _as_pose(pose, name: str = "pose") -> np.ndarray:
    H = _checks.real_values(name, pose, unit="m", allow_nan=True, allow_inf=True)
    if H.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 homogeneous transform, got shape {H.shape}")
    if not np.isfinite(H).all():
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    if not np.allclose(H[3], [0, 0, 0, 1]):
        raise ValueError(f"{name} must have last row [0, 0, 0, 1], got {H[3]}")
    return H


def _finite(result: np.ndarray, what: str) -> np.ndarray:
    """``result``, or a ValueError when the arithmetic overflowed (extreme inputs)."""
    if not np.isfinite(result).all():
        raise ValueError(f"{what} is not finite: the coordinates or camera parameters are too extreme for float64")
    return result


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with OpenCV's lens distortion.

    Parameters
    ----------
    fx, fy : float
        Focal lengths, px.
    cx, cy : float
        Principal point, px.
    width, height : int
        Image size, px.
    dist : tuple of float
        OpenCV distortion coefficients ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``,
        dimensionless; 4, 5 or 8 of them (all zero by default: no distortion).

    Raises
    ------
    TypeError
        If a focal length, the principal point or a coefficient is not a real number,
        or the image size is not an integer.
    ValueError
        If one is not finite, a focal length is not positive, the image size is not
        from 1 to :data:`MAX_IMAGE_SIDE`, or ``dist`` has a length other than 4, 5 or 8.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = PAL_WIDTH
    height: int = PAL_HEIGHT
    dist: tuple = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    def __post_init__(self):
        for name in ("fx", "fy"):
            object.__setattr__(self, name, number(name, getattr(self, name), minimum=0.0, strict=True, unit="px"))
        for name in ("cx", "cy"):
            object.__setattr__(self, name, number(name, getattr(self, name), unit="px"))
        for name in ("width", "height"):
            object.__setattr__(self, name, _checks.integer(name, getattr(self, name), minimum=1,
                                                           maximum=MAX_IMAGE_SIDE, unit="px"))
        dist = tuple(float(d) for d in _checks.real_values("dist", self.dist).ravel())
        if len(dist) not in _SUPPORTED_DIST_LENGTHS:
            raise ValueError(
                f"dist must hold 4, 5 or 8 OpenCV coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]), "
                f"got {len(dist)}; thin-prism and tilted-sensor models are not supported"
            )
        object.__setattr__(self, "dist", dist)

    # --- construction -------------------------------------------------------------
    @classmethod
    def pal(cls, focal_length: float = DEFAULT_FOCAL_LENGTH, dist=(0.0, 0.0, 0.0, 0.0, 0.0)) -> "Camera":
        """The default camera: a 768×576 PAL CCD with square 8.33 µm pixels.

        Parameters
        ----------
        focal_length : float, optional
            Lens focal length, m (default :data:`DEFAULT_FOCAL_LENGTH`, 8 mm), at most
            :data:`MAX_FOCAL_LENGTH`.
        dist : sequence of float, optional
            OpenCV distortion coefficients.

        Returns
        -------
        Camera

        Raises
        ------
        TypeError
            If ``focal_length`` or a coefficient is not a real number.
        ValueError
            If ``focal_length`` is not in (0, ``MAX_FOCAL_LENGTH``], or ``dist`` is not
            valid (see :class:`Camera`).

        Notes
        -----
        Every number here is an assumption, not the paper's: the paper names
        a Pulnix CCD camera and nothing more. The principal point is the image centre,
        ``((W - 1) / 2, (H - 1) / 2)`` in OpenCV's pixel-centre convention.
        """
        focal_length = number("focal_length", focal_length, minimum=0.0, strict=True, maximum=MAX_FOCAL_LENGTH,
                              unit="m")
        f = focal_length / PIXEL_PITCH
        return cls(f, f, (PAL_WIDTH - 1) / 2, (PAL_HEIGHT - 1) / 2, PAL_WIDTH, PAL_HEIGHT, dist)

    @classmethod
    def from_opencv(cls, camera_matrix, dist_coeffs, image_size) -> "Camera":
        """A camera from OpenCV's calibration output.

        Parameters
        ----------
        camera_matrix : array_like, shape (3, 3)
            Intrinsic matrix K, px.
        dist_coeffs : array_like, 4, 5 or 8 values
            Distortion coefficients in OpenCV's order.
        image_size : (int, int)
            ``(width, height)``, px, as passed to ``cv2.calibrateCamera``.

        Returns
        -------
        Camera

        Raises
        ------
        TypeError
            If ``camera_matrix`` or ``dist_coeffs`` holds other than real numbers, or
            ``image_size`` is not a pair of integers.
        ValueError
            If ``camera_matrix`` is not a finite 3x3 matrix of OpenCV's form (no skew,
            last row ``[0, 0, 1]``), or the values are not valid for :class:`Camera`.
        """
        K = _checks.real_values("camera_matrix", camera_matrix, unit="px", allow_nan=True, allow_inf=True)
        if K.shape != (3, 3):
            raise ValueError(f"camera_matrix must be 3x3, got {K.shape}")
        if not np.isfinite(K).all():
            raise ValueError("camera_matrix must be finite")
        if abs(K[0, 1]) > 1e-9 * abs(K[0, 0]):
            raise ValueError("a skewed camera matrix (K[0, 1] != 0) is not supported")
        if not np.allclose(K[1, 0], 0.0) or not np.allclose(K[2], [0.0, 0.0, 1.0]):
            raise ValueError(f"camera_matrix must have K[1, 0] = 0 and last row [0, 0, 1] (OpenCV's form), "
                             f"got rows {K[1].tolist()} and {K[2].tolist()}; divide by K[2, 2] if it is scaled")
        try:
            size = None if isinstance(image_size, (str, bytes, dict, set)) else len(image_size)
        except TypeError:
            size = None
        if size is None:
            raise TypeError(f"image_size must be a pair (width, height) of integers, px, got {image_size!r}")
        if size != 2:
            raise ValueError(f"image_size must be (width, height), got {len(image_size)} values")
        width, height = image_size
        width = _checks.integer("image_size width", width, unit="px")
        height = _checks.integer("image_size height", height, unit="px")
        dist = _checks.real_values("dist_coeffs", dist_coeffs).ravel()
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], width, height, tuple(dist))

    def crop(self, x0: int, y0: int, width: int, height: int) -> "Camera":
        """The same camera seeing only the region ``[x0, x0+width) × [y0, y0+height)``.

        Pixel ``(u, v)`` of the crop is pixel ``(u + x0, v + y0)`` of this camera, exactly
        (the distortion acts on normalised coordinates, so only the principal point
        moves). Rendering a crop costs less than a whole frame.

        Parameters
        ----------
        x0, y0 : int
            Top-left pixel of the region in this camera's image, px.
        width, height : int
            Size of the region, px, positive.

        Returns
        -------
        Camera
            The cropped camera (same lens, principal point moved by ``(-x0, -y0)``).

        Raises
        ------
        TypeError
            For a value that is not an integer (a float such as 10.0 is refused).
        ValueError
            For an offset beyond ``±MAX_IMAGE_SIDE`` or a size not from 1 to
            :data:`MAX_IMAGE_SIDE`.
        """
        x0 = _checks.integer("x0", x0, minimum=-MAX_IMAGE_SIDE, maximum=MAX_IMAGE_SIDE, unit="px")
        y0 = _checks.integer("y0", y0, minimum=-MAX_IMAGE_SIDE, maximum=MAX_IMAGE_SIDE, unit="px")
        width = _checks.integer("width", width, minimum=1, maximum=MAX_IMAGE_SIDE, unit="px")
        height = _checks.integer("height", height, minimum=1, maximum=MAX_IMAGE_SIDE, unit="px")
        return Camera(self.fx, self.fy, self.cx - x0, self.cy - y0, width, height, self.dist)

    # --- OpenCV views -------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """The intrinsic matrix, shape (3, 3), px."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        """The distortion coefficients as OpenCV takes them, shape (n,)."""
        return np.array(self.dist, dtype=float)

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero.

        Returns
        -------
        bool
            False for an ideal pinhole (projection then skips :meth:`distort`).
        """
        return any(d != 0.0 for d in self.dist)

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``, px."""
        return (self.width, self.height)

    # --- forward model ------------------------------------------------------------
    def distort(self, normalised) -> np.ndarray:
        """Apply the lens distortion to ideal normalised image coordinates.

        Parameters
        ----------
        normalised : array_like, shape (N, 2)
            ``(x/z, y/z)`` of points in the camera frame, dimensionless.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Distorted normalised coordinates (OpenCV's ``x''``, ``y''``).

        Raises
        ------
        TypeError
            If a coordinate is not a real number.
        ValueError
            If ``normalised`` is not of shape (N, 2) or not finite, or the distortion
            overflows (points far outside the field of view).
        """
        return self._distort(_as_points(normalised, 2, "normalised", unit=""))

    def _distort(self, xy: np.ndarray) -> np.ndarray:
        out = _lens.distort(np.ascontiguousarray(xy, dtype=np.float64), _lens.coefficients(self.dist))
        return _finite(out, "the distorted coordinates")

    def project(self, points_camera) -> np.ndarray:
        """Project points given in the camera frame to pixels.

        Parameters
        ----------
        points_camera : array_like, shape (N, 3)
            Points in the camera frame, m; every ``z`` must be positive.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Pixel coordinates ``(u, v)``, px.

        Raises
        ------
        TypeError
            If a coordinate is not a real number.
        ValueError
            If ``points_camera`` is not of shape (N, 3) or not finite, a point is not in
            front of the camera, or the projection overflows.
        """
        return self._project(_as_points(points_camera, 3, "points_camera", unit="m"))

    def _project(self, P: np.ndarray) -> np.ndarray:
        z = P[:, 2]
        if np.any(z <= 0):
            raise ValueError(f"{int(np.sum(z <= 0))} point(s) are not in front of the camera (z <= 0)")
        with np.errstate(all="ignore"):
            xy = P[:, :2] / z[:, None]
        if self.has_distortion:
            xy = self._distort(_finite(xy, "the normalised coordinates"))
        with np.errstate(all="ignore"):
            uv = np.stack([self.fx * xy[:, 0] + self.cx, self.fy * xy[:, 1] + self.cy], axis=1)
        return _finite(uv, "the projection")

    def project_object(self, points_object, cam_H_obj) -> np.ndarray:
        """Project points of an object seen at pose ``cam_H_obj`` (ᶜH_o).

        Parameters
        ----------
        points_object : array_like, shape (N, 3)
            Points in the object frame, m.
        cam_H_obj : array_like, shape (4, 4)
            Object-to-camera transform.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Pixel coordinates, px.

        Raises
        ------
        TypeError
            If a coordinate is not a real number.
        ValueError
            If the points are not of shape (N, 3), the pose not a finite 4x4 transform,
            a point is not in front of the camera, or the projection overflows.
        """
        H = _as_pose(cam_H_obj, "cam_H_obj")
        P = _as_points(points_object, 3, "points_object", unit="m")
        with np.errstate(all="ignore"):
            Pc = P @ H[:3, :3].T + H[:3, 3]
        return self._project(_finite(Pc, "points_object in the camera frame"))

    def world_to_screen(self, points_world, world_H_cam) -> np.ndarray:
        """The paper's World-to-Screen module (Fig. 3 and 5, module (1)).

        Parameters
        ----------
        points_world : array_like, shape (N, 3)
            Points in the stationary world frame W, m.
        world_H_cam : array_like, shape (4, 4)
            Pose of the camera in W (ᵂH_c).

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Where the points appear in the image, px.

        Raises
        ------
        TypeError
            If a coordinate is not a real number.
        ValueError
            As :meth:`project_object`; also if ``world_H_cam`` is singular.
        """
        H = _as_pose(world_H_cam, "world_H_cam")
        try:
            with np.errstate(all="ignore"):
                inverse = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            raise ValueError("world_H_cam is singular: not a pose") from None
        return self.project_object(points_world, _finite(inverse, "the inverse of world_H_cam"))

    # --- inverse model ------------------------------------------------------------
    def undistort_pixels(self, pixels) -> np.ndarray:
        """Normalised ideal coordinates ``(x/z, y/z)`` of the rays through ``pixels``.

        Parameters
        ----------
        pixels : array_like, shape (N, 2)
            Pixel coordinates, px.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Normalised coordinates, dimensionless.

        Raises
        ------
        TypeError
            If a coordinate is not a real number.
        ValueError
            If ``pixels`` is not of shape (N, 2) or not finite, or the inversion does not
            give finite coordinates.

        Notes
        -----
        ``cv2.undistortPoints`` iterates a fixed 5 times by default, which leaves an
        error of a good fraction of a pixel near the corners of a strongly distorted
        image; here it iterates to convergence (1e-12 in normalised units).
        """
        return self._undistort(_as_points(pixels, 2, "pixels"))

    def _undistort(self, uv: np.ndarray) -> np.ndarray:
        if not self.has_distortion:
            with np.errstate(all="ignore"):
                xy = np.stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy], axis=1)
            return _finite(xy, "the normalised coordinates")
        criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        out = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist_coeffs, criteria=criteria)
        return _finite(out.reshape(-1, 2).astype(float), "the undistorted coordinates")

    # --- the 1-DOF special case ---------------------------------------------------
    def lens_gain(self, depth: float) -> float:
        """The paper's lens gain K_l (§3.2): pixels per metre of lateral motion.

        A point on a plane parallel to the image, ``depth`` in front of the camera and
        near the optical axis, moves ``fx / depth`` pixels per metre it moves along
        ``x`` (pinhole, distortion neglected near the axis).

        Parameters
        ----------
        depth : float
            Distance of the plane from the camera centre, m.

        Returns
        -------
        float
            K_l, px/m.

        Raises
        ------
        TypeError
            If ``depth`` is not a real number.
        ValueError
            If it is not finite and positive, or so small that K_l overflows.
        """
        gain = self.fx / number("depth", depth, minimum=0.0, strict=True, unit="m")
        if not np.isfinite(gain):
            raise ValueError(f"depth {depth!r} m is too small: K_l = fx/depth is not finite")
        return gain
