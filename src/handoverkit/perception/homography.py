"""Homography template tracking and the 3-D feature points it yields (seed 004 II-B, eq. 16).

Seed 004 servos the camera on 3-D feature points ``s_i`` of a planar,
textured face of the object. Instead of tracking each 2-D feature on its own
(KLT, whose features drift apart), it estimates one homography ``H_k`` per
frame between the reference (target) image and the current image with a
ZNCC-type template tracker, and regenerates the 2-D features from it:

    mu_ik [u_ik, v_ik, 1]^T = H_k [u*_i, v*_i, 1]^T    for all i,      (16)

where ``[u*_i, v*_i]`` are chosen freely on the reference image and
``mu_ik`` is an auxiliary scale. Because the tracker always compares the
current image with the reference, errors do not accumulate, and the features
always respect the rigid-plane constraint. The 2-D features become 3-D points
through the aligned depth image and the camera intrinsics.

What is here:

- :class:`CameraIntrinsics`: the pinhole model, ``project`` and
  ``backproject``, with typical RealSense D435i values.
- :class:`HomographyTracker`: OpenCV's ``findTransformECC`` with
  ``MOTION_HOMOGRAPHY`` (the enhanced correlation coefficient is a ZNCC: the
  zero-mean normalised cross-correlation of the template and the warped
  image), coarse to fine over an image pyramid, warm-started from the last
  good estimate. A lost track is reported (``ok=False`` and a reason), never
  returned as a plausible but wrong homography.
- :func:`features_from_homography` (eq. 16 with ``mu`` eliminated),
  :func:`features_3d` (depth sampling and back-projection) and
  :func:`homography_problem` (the geometric sanity checks the tracker applies).

Pixel coordinates follow OpenCV: ``u`` to the right, ``v`` down, integer
values at pixel centres, ``(0, 0)`` the centre of the top-left pixel. The
camera frame is OpenCV's too: ``z`` forward along the optical axis, ``x``
right, ``y`` down.

OpenCV is an optional dependency (``pip install "handoverkit[vision]"``). It is
imported only when a tracker is built, so this module (and handoverkit)
imports without it; the pure functions here need only numpy.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handoverkit.errors import ConfigError, InputError, NotAvailableError

__all__ = [
    "CameraIntrinsics",
    "HomographyTracker",
    "TrackResult",
    "features_3d",
    "features_from_homography",
    "homography_problem",
]

_INSTALL_HINT = 'pip install "handoverkit[vision]"'
_MIN_LEVEL_SIDE_PX = 16  # the coarsest pyramid level keeps templates this many px a side
_MIN_TEMPLATE_SIDE_PX = 8
_MIN_TEMPLATE_STD = 1e-3  # relative to the intensity range: below this the patch has no texture


def _import_cv2() -> Any:
    """OpenCV, imported on first use; :class:`NotAvailableError` with the install hint if absent."""
    try:
        return importlib.import_module("cv2")
    except ImportError as exc:
        raise NotAvailableError(
            f"homography tracking needs OpenCV (opencv-python-headless), which is not "
            f"installed; install it with: {_INSTALL_HINT}"
        ) from exc


def _is_real(x: object) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _is_int(x: object) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool)


# --------------------------------------------------------------------------- camera model


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an undistorted (or rectified) image.

    Pixel ``(u, v)`` and camera-frame point ``(x, y, z)`` (OpenCV convention:
    ``z`` forward, ``x`` right, ``y`` down, integer pixel coordinates at pixel
    centres) are related by ``u = fx x / z + cx`` and ``v = fy y / z + cy``.

    Attributes:
        fx: focal length along ``u``, px.
        fy: focal length along ``v``, px.
        cx: principal point, ``u`` coordinate, px.
        cy: principal point, ``v`` coordinate, px.
        width: image width, px (columns).
        height: image height, px (rows).
    """

    fx: float  # px
    fy: float  # px
    cx: float  # px
    cy: float  # px
    width: int  # px
    height: int  # px

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"CameraIntrinsics.{name}: expected a finite number > 0 (px), got {value!r}"
                )
        for name in ("cx", "cy"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value)):
                raise ConfigError(
                    f"CameraIntrinsics.{name}: expected a finite number (px), got {value!r}"
                )
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (_is_int(value) and value >= 1):
                raise ConfigError(
                    f"CameraIntrinsics.{name}: expected an integer >= 1 (px), got {value!r}"
                )

    @classmethod
    def d435i_320x240(cls) -> CameraIntrinsics:
        """Typical Intel RealSense D435i colour-stream intrinsics at 320x240.

        Assumption, not a calibration: the D435i colour stream at 640x480 has
        ``fx ~ fy ~ 615`` px with the principal point near the image centre
        (``cx ~ 320``, ``cy ~ 240``), the values RealSense units typically
        report; halved for 320x240 that is ``fx = fy = 307.5``, ``cx = 160``,
        ``cy = 120``. Seed 004's eye-in-hand camera is a RealSense; use your
        own unit's calibration (``rs2_intrinsics``) on a real robot.
        """
        return cls(fx=307.5, fy=307.5, cx=160.0, cy=120.0, width=320, height=240)

    @property
    def K(self) -> np.ndarray:
        """The camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, ``(3, 3)``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pixels of camera-frame points.

        Args:
            points_cam: ``(..., 3)`` points in the camera frame, m; every ``z > 0``.

        Returns:
            ``(..., 2)`` pixel coordinates ``(u, v)``, px (not clipped to the image).

        Raises:
            InputError: wrong shape, non-finite values, or a point with ``z <= 0``.
        """
        p = np.asarray(points_cam, dtype=float)
        if p.ndim < 1 or p.shape[-1] != 3:
            raise InputError(
                f"CameraIntrinsics.project: points_cam expected shape (..., 3), got {p.shape}"
            )
        if not np.all(np.isfinite(p)):
            raise InputError("CameraIntrinsics.project: points_cam has non-finite values")
        z = p[..., 2]
        if np.any(z <= 0):
            bad = np.flatnonzero(z.reshape(-1) <= 0)
            raise InputError(
                f"CameraIntrinsics.project: expected z > 0 (in front of the camera), "
                f"got z <= 0 at flat indices {bad[:10].tolist()}"
            )
        u = self.fx * p[..., 0] / z + self.cx
        v = self.fy * p[..., 1] / z + self.cy
        return np.stack([u, v], axis=-1)

    def backproject(self, uv: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """Camera-frame points of pixels with known depth.

        Args:
            uv: ``(..., 2)`` pixel coordinates, px.
            depth_m: ``(...)`` depth of each pixel along the optical axis (the
                ``z`` coordinate, as a RealSense reports it, not the ray length), m; > 0.

        Returns:
            ``(..., 3)`` points ``(x, y, z)`` in the camera frame, m.

        Raises:
            InputError: mismatched shapes, non-finite values, or a depth <= 0.
        """
        q = np.asarray(uv, dtype=float)
        z = np.asarray(depth_m, dtype=float)
        if q.ndim < 1 or q.shape[-1] != 2:
            raise InputError(
                f"CameraIntrinsics.backproject: uv expected shape (..., 2), got {q.shape}"
            )
        if z.shape != q.shape[:-1]:
            raise InputError(
                f"CameraIntrinsics.backproject: depth_m expected shape {q.shape[:-1]} "
                f"(one per pixel), got {z.shape}"
            )
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(z))):
            raise InputError("CameraIntrinsics.backproject: uv or depth_m has non-finite values")
        if np.any(z <= 0):
            raise InputError("CameraIntrinsics.backproject: expected depth_m > 0 everywhere")
        x = (q[..., 0] - self.cx) / self.fx * z
        y = (q[..., 1] - self.cy) / self.fy * z
        return np.stack([x, y, z], axis=-1)


# --------------------------------------------------------------------------- eq. (16)


def _as_homography(name: str, H: np.ndarray) -> np.ndarray:
    M = np.asarray(H, dtype=float)
    if M.shape != (3, 3):
        raise InputError(f"{name}: expected a (3, 3) homography, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InputError(f"{name}: expected a finite homography, got {M!r}")
    return M


def features_from_homography(H: np.ndarray, ref_points_uv: np.ndarray) -> np.ndarray:
    """Current 2-D features from the reference ones through the homography (seed 004 eq. 16).

    ``mu_i [u_i, v_i, 1]^T = H [u*_i, v*_i, 1]^T`` with the auxiliary scale
    ``mu_i`` (the third row) divided out: ``u_i = (H[0] . p*_i) / mu_i``,
    ``v_i = (H[1] . p*_i) / mu_i``, ``p*_i = [u*_i, v*_i, 1]``.

    Args:
        H: ``(3, 3)`` homography, reference pixels -> current pixels (any scale).
        ref_points_uv: ``(..., 2)`` feature pixels ``(u*, v*)`` on the reference image, px.

    Returns:
        ``(..., 2)`` the features ``(u, v)`` in the current image, px.

    Raises:
        InputError: wrong shapes, non-finite values (such as the NaN homography of
            a lost track), or a point that ``H`` sends to or beyond the line at
            infinity (``mu_i / H[2, 2] <= 0``).
    """
    M = _as_homography("features_from_homography: H", H)
    p = np.asarray(ref_points_uv, dtype=float)
    if p.ndim < 1 or p.shape[-1] != 2:
        raise InputError(
            f"features_from_homography: ref_points_uv expected shape (..., 2), got {p.shape}"
        )
    if not np.all(np.isfinite(p)):
        raise InputError("features_from_homography: ref_points_uv has non-finite values")
    if M[2, 2] < 0:
        M = -M  # the same homography; makes mu > 0 mean "in front of the line at infinity"
    mapped = p @ M[:, :2].T + M[:, 2]
    mu = mapped[..., 2]
    scale = float(np.max(np.abs(M)))
    if np.any(mu <= 1e-12 * scale):
        bad = np.flatnonzero(mu.reshape(-1) <= 1e-12 * scale)
        raise InputError(
            f"features_from_homography: H maps reference points at flat indices "
            f"{bad[:10].tolist()} to or beyond the line at infinity (mu <= 0)"
        )
    return mapped[..., :2] / mu[..., None]


def features_3d(
    uv: np.ndarray,
    depth_image: np.ndarray,
    intrinsics: CameraIntrinsics,
    *,
    interpolation: str = "nearest",
    depth_scale_m: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """3-D feature points from 2-D features and an aligned depth image (seed 004 II-B).

    The depth is sampled at each feature and the pixel back-projected with
    :meth:`CameraIntrinsics.backproject`. A feature is invalid when it falls
    outside the image or its depth is missing: NaN, infinite or ``<= 0`` (a
    RealSense writes 0 where it has no depth). With ``"bilinear"`` a feature
    is invalid as soon as one of its four neighbours is, so depth is never
    blended across a hole.

    Args:
        uv: ``(n, 2)`` feature pixels ``(u, v)`` in the image the depth is aligned to, px.
        depth_image: ``(height, width)`` depth along the optical axis, in units of
            ``depth_scale_m`` (float metres, or a ``uint16`` RealSense ``z16`` image
            with ``depth_scale_m=0.001``); the shape of ``intrinsics``.
        intrinsics: the camera model of that image.
        interpolation: ``"nearest"`` (the pixel whose centre is closest) or ``"bilinear"``.
        depth_scale_m: metres per depth unit, > 0.

    Returns:
        ``(points_cam, valid)``: ``(n, 3)`` points in the camera frame, m (NaN
        rows where invalid), and the ``(n,)`` boolean validity mask.

    Raises:
        ConfigError: unknown ``interpolation`` or a bad ``depth_scale_m``.
        InputError: wrong shapes, a depth image that does not match the
            intrinsics, or non-finite pixel coordinates.
    """
    valid_modes = ("nearest", "bilinear")
    if interpolation not in valid_modes:
        raise ConfigError(
            f"features_3d.interpolation: expected one of {list(valid_modes)}, got {interpolation!r}"
        )
    if not (_is_real(depth_scale_m) and math.isfinite(depth_scale_m) and depth_scale_m > 0):
        raise ConfigError(
            f"features_3d.depth_scale_m: expected a finite number > 0, got {depth_scale_m!r}"
        )
    q = np.asarray(uv, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2:
        raise InputError(f"features_3d: uv expected shape (n, 2), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError("features_3d: uv has non-finite values")
    d = np.asarray(depth_image)
    expected = (intrinsics.height, intrinsics.width)
    if d.shape != expected:
        raise InputError(
            f"features_3d: depth_image expected shape {expected} (height, width of the "
            f"intrinsics), got {d.shape}"
        )
    if not (np.issubdtype(d.dtype, np.integer) or np.issubdtype(d.dtype, np.floating)):
        raise InputError(f"features_3d: depth_image expected a numeric dtype, got {d.dtype}")
    depth = d.astype(float) * float(depth_scale_m)
    h, w = expected
    u, v = q[:, 0], q[:, 1]
    n = q.shape[0]
    z = np.full(n, np.nan)
    if interpolation == "nearest":
        col = np.floor(u + 0.5)
        row = np.floor(v + 0.5)
        inside = (col >= 0) & (col <= w - 1) & (row >= 0) & (row <= h - 1)
        z[inside] = depth[row[inside].astype(int), col[inside].astype(int)]
    else:
        inside = (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
        ui, vi = u[inside], v[inside]
        c0 = np.clip(np.floor(ui), 0, max(w - 2, 0)).astype(int)
        r0 = np.clip(np.floor(vi), 0, max(h - 2, 0)).astype(int)
        c1 = np.minimum(c0 + 1, w - 1)
        r1 = np.minimum(r0 + 1, h - 1)
        a = ui - c0
        b = vi - r0
        d00, d01 = depth[r0, c0], depth[r0, c1]
        d10, d11 = depth[r1, c0], depth[r1, c1]
        corners = np.stack([d00, d01, d10, d11])
        good = np.all(np.isfinite(corners) & (corners > 0), axis=0)
        zi = (1 - b) * ((1 - a) * d00 + a * d01) + b * ((1 - a) * d10 + a * d11)
        z[inside] = np.where(good, zi, np.nan)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z) & (z > 0)
    points = np.full((n, 3), np.nan)
    if np.any(valid):
        points[valid] = intrinsics.backproject(q[valid], z[valid])
    return points, valid


# --------------------------------------------------------------------------- sanity checks


def homography_problem(
    H: np.ndarray,
    corners_ref_uv: np.ndarray,
    image_size_wh: tuple[int, int],
    *,
    max_scale: float = 4.0,
) -> str:
    """Why a homography cannot be a tracked planar patch, or ``""`` if it can.

    The checks, in order: ``H`` is finite and ``H[2, 2] != 0``; every corner
    stays in front of the line at infinity (``mu > 0`` in eq. 16 with
    ``H[2, 2] = 1``); ``det(H) > 0`` (a camera cannot see the patch mirrored);
    the mapped corners form a convex quadrilateral with the reference's
    orientation; its area is within ``[1 / max_scale^2, max_scale^2]`` times the
    reference's; every corner lies inside the image. (Given the first three,
    the quadrilateral is always convex; the fourth check guards against
    numerically collapsed ones.)

    Args:
        H: ``(3, 3)`` homography, reference pixels -> current pixels.
        corners_ref_uv: ``(4, 2)`` corners of the reference patch, in order
            around it (top-left, top-right, bottom-right, bottom-left), px.
        image_size_wh: ``(width, height)`` of the current image, px; corners
            must lie within ``[0, width - 1] x [0, height - 1]``.
        max_scale: largest accepted change of the patch's linear size, > 1.

    Returns:
        ``""`` when ``H`` passes, else a one-line reason.

    Raises:
        ConfigError: ``max_scale <= 1``.
        InputError: ``H`` or ``corners_ref_uv`` of the wrong shape.
    """
    if not (_is_real(max_scale) and math.isfinite(max_scale) and max_scale > 1):
        raise ConfigError(
            f"homography_problem.max_scale: expected a finite number > 1, got {max_scale!r}"
        )
    c = np.asarray(corners_ref_uv, dtype=float)
    if c.shape != (4, 2):
        raise InputError(f"homography_problem: corners_ref_uv expected shape (4, 2), got {c.shape}")
    M = np.asarray(H, dtype=float)
    if M.shape != (3, 3):
        raise InputError(f"homography_problem: H expected shape (3, 3), got {M.shape}")
    if not np.all(np.isfinite(M)) or abs(M[2, 2]) < 1e-12 * max(float(np.max(np.abs(M))), 1e-300):
        return "degenerate homography: non-finite entries or H[2,2] = 0"
    M = M / M[2, 2]
    mu = c @ M[2, :2] + M[2, 2]
    if np.any(mu <= 1e-9):
        i = int(np.argmin(mu))
        return f"degenerate homography: corner {i} maps to or beyond the line at infinity"
    det = float(np.linalg.det(M))
    if not det > 0:
        return f"degenerate homography: det(H) = {det:.3g} <= 0 (the patch is mirrored)"
    q = (c @ M[:2, :2].T + M[:2, 2]) / mu[:, None]
    e = np.roll(q, -1, axis=0) - q
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    e_ref = np.roll(c, -1, axis=0) - c
    cross_ref = (
        e_ref[:, 0] * np.roll(e_ref, -1, axis=0)[:, 1]
        - e_ref[:, 1] * np.roll(e_ref, -1, axis=0)[:, 0]
    )
    sign = 1.0 if float(np.sum(cross_ref)) > 0 else -1.0
    if not np.all(sign * cross > 0):
        return "degenerate homography: the mapped patch is not a convex quadrilateral"
    area = 0.5 * abs(float(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1])))
    area_ref = 0.5 * abs(
        float(np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1]))
    )
    ratio = area / area_ref if area_ref > 0 else math.inf
    if not (1.0 / max_scale**2 <= ratio <= max_scale**2):
        return (
            f"degenerate homography: the patch's area changed {ratio:.3g}x "
            f"(accepted: 1/{max_scale:g}^2 to {max_scale:g}^2)"
        )
    w, h = image_size_wh
    outside = (q[:, 0] < 0) | (q[:, 0] > w - 1) | (q[:, 1] < 0) | (q[:, 1] > h - 1)
    if np.any(outside):
        i = int(np.flatnonzero(outside)[0])
        return (
            f"patch out of view: corner {i} maps to ({q[i, 0]:.1f}, {q[i, 1]:.1f}), "
            f"outside the {w}x{h} image"
        )
    return ""


# --------------------------------------------------------------------------- the tracker


@dataclass(frozen=True, slots=True)
class TrackResult:
    """The tracker's answer for one frame.

    Attributes:
        H: ``(3, 3)`` homography, reference pixels -> current pixels, normalised
            to ``H[2, 2] = 1``; all NaN when ``ok`` is False, so a lost track
            cannot be used by mistake (eq. 16 then raises).
        correlation: the enhanced correlation coefficient (a ZNCC, in
            ``[-1, 1]``) of the template and the current image warped by the
            estimate, both blurred by ``gauss_filt_size``, at the finest pyramid
            level, as ECC reports it; NaN when ECC did not finish.
        ok: True when the estimate passed every check.
        reason: ``""`` when ``ok``, else why the track is lost.
        corners_uv: ``(4, 2)`` the patch corners in the current image, px
            (top-left, top-right, bottom-right, bottom-left); NaN when not ``ok``.
    """

    H: np.ndarray
    correlation: float
    ok: bool
    reason: str
    corners_uv: np.ndarray = field(repr=False)


class HomographyTracker:
    """ZNCC template tracking of a planar textured patch (seed 004 II-B).

    The template is the patch ``roi`` of the reference image. Each call to
    :meth:`track` estimates the homography from reference pixels to the
    current image's pixels with OpenCV's ``findTransformECC``
    (``MOTION_HOMOGRAPHY``), which maximises the enhanced correlation
    coefficient, a zero-mean normalised cross-correlation, and so is
    insensitive to gain and offset changes of the image. It runs coarse to
    fine over a Gaussian pyramid, starting from the last good estimate.

    The track is declared lost (``ok=False``, a reason, NaN ``H``) when ECC
    raises (it does when it cannot converge, e.g. on a blank or unrelated
    image), when the final correlation is below ``min_correlation``, or when
    :func:`homography_problem` rejects the estimate (mirrored or collapsed
    patch, a corner outside the image). A lost frame does not change the
    state: the next call starts again from the last good estimate, which
    recovers the track when the patch comes back near where it was lost (there
    is no global re-detection). :meth:`reset` restarts from a given
    homography or the identity.

    Args:
        reference_image: the target image, ``(h, w)`` grayscale or
            ``(h, w, 3)`` BGR (``(h, w, 4)`` BGRA), ``uint8``, ``uint16`` or float.
        roi: the patch ``(x, y, width, height)`` in the reference image, px
            (``None``: the whole image, which only tracks while every corner of
            the image stays in view, i.e. hardly at all; give the object's
            face). Its corners are the ones checked and reported; the template
            pixels keep a few px clear of its edge (see :func:`_template_box`),
            so a roi cut exactly around the face is right.
        levels: pyramid levels, >= 1; capped so that the coarsest template is
            at least 16 px a side (the number used is :attr:`levels_used`).
        iterations: the most ECC iterations per level, >= 1.
        eps: ECC stops at a level when the correlation gains less than this
            in one iteration, > 0.
        min_correlation: the lowest final correlation of a good track, in ``[0, 1)``.
        max_scale: the largest accepted change of the patch's linear size, > 1.
        gauss_filt_size: the Gaussian blur applied to both images at every
            pyramid level before ECC (the template is cut from the blurred
            reference), an odd integer >= 1, px (1: no blur). OpenCV's own
            default is 5.
        image_size: ``(width, height)`` of the frames to track in, px; ``None``:
            the reference image's (a reference shot with the same camera). A
            template from another source (an object's label texture) gives the
            camera's size here.

    Attributes:
        corners_ref_uv: ``(4, 2)`` the roi's corner pixels in the reference
            image (top-left, top-right, bottom-right, bottom-left), px.
        levels_used: the pyramid levels used (``levels`` capped).
        n_lost: frames lost since the tracker was built or last reset.

    Raises:
        NotAvailableError: OpenCV is not installed.
        ConfigError: a parameter out of range, or a roi outside the image.
        InputError: an empty or malformed reference image, or a patch with no texture.
    """

    def __init__(
        self,
        reference_image: np.ndarray,
        *,
        roi: tuple[int, int, int, int] | None = None,
        levels: int = 3,
        iterations: int = 50,
        eps: float = 1e-4,
        min_correlation: float = 0.8,
        max_scale: float = 4.0,
        gauss_filt_size: int = 5,
        image_size: tuple[int, int] | None = None,
    ) -> None:
        self._cv2 = _import_cv2()
        if not (_is_int(levels) and levels >= 1):
            raise ConfigError(f"HomographyTracker.levels: expected an integer >= 1, got {levels!r}")
        if not (_is_int(iterations) and iterations >= 1):
            raise ConfigError(
                f"HomographyTracker.iterations: expected an integer >= 1, got {iterations!r}"
            )
        if not (_is_real(eps) and math.isfinite(eps) and eps > 0):
            raise ConfigError(f"HomographyTracker.eps: expected a finite number > 0, got {eps!r}")
        if not (_is_real(min_correlation) and 0 <= min_correlation < 1):
            raise ConfigError(
                f"HomographyTracker.min_correlation: expected a number in [0, 1), "
                f"got {min_correlation!r}"
            )
        if not (_is_real(max_scale) and math.isfinite(max_scale) and max_scale > 1):
            raise ConfigError(
                f"HomographyTracker.max_scale: expected a finite number > 1, got {max_scale!r}"
            )
        if not (_is_int(gauss_filt_size) and gauss_filt_size >= 1 and gauss_filt_size % 2 == 1):
            raise ConfigError(
                f"HomographyTracker.gauss_filt_size: expected an odd integer >= 1, "
                f"got {gauss_filt_size!r}"
            )
        ref = self._gray("reference_image", reference_image)
        h, w = ref.shape
        if roi is None:
            roi = (0, 0, w, h)
        if not (isinstance(roi, tuple | list) and len(roi) == 4 and all(_is_int(r) for r in roi)):
            raise ConfigError(
                f"HomographyTracker.roi: expected (x, y, width, height) integers, got {roi!r}"
            )
        x0, y0, rw, rh = (int(r) for r in roi)
        if not (
            x0 >= 0
            and y0 >= 0
            and rw >= _MIN_TEMPLATE_SIDE_PX
            and rh >= _MIN_TEMPLATE_SIDE_PX
            and x0 + rw <= w
            and y0 + rh <= h
        ):
            raise ConfigError(
                f"HomographyTracker.roi: expected a patch at least {_MIN_TEMPLATE_SIDE_PX} px a "
                f"side inside the {w}x{h} reference image, got {roi!r}"
            )
        template = ref[y0 : y0 + rh, x0 : x0 + rw]
        self._reference_gray = ref
        self._patch_mask = np.zeros(ref.shape, np.uint8)
        self._patch_mask[y0 : y0 + rh, x0 : x0 + rw] = 1
        span = float(ref.max() - ref.min())
        if not float(template.std()) > _MIN_TEMPLATE_STD * max(span, 1e-12):
            raise InputError(
                f"HomographyTracker.reference_image: the patch {roi!r} has no texture "
                f"(constant intensity); a template tracker needs a textured patch"
            )
        half = int(gauss_filt_size) // 2
        xa, xb, ya, yb = _template_box((x0, y0, rw, rh), 0, half)
        if min(xb - xa + 1, yb - ya + 1) < _MIN_TEMPLATE_SIDE_PX:
            raise ConfigError(
                f"HomographyTracker.roi: expected a patch at least "
                f"{_MIN_TEMPLATE_SIDE_PX + 2 * half} px a side with gauss_filt_size "
                f"{gauss_filt_size}, got {roi!r}"
            )
        levels_used = 1
        while levels_used < levels:
            xa, xb, ya, yb = _template_box((x0, y0, rw, rh), levels_used, half)
            if min(xb - xa + 1, yb - ya + 1) < _MIN_LEVEL_SIDE_PX:
                break
            levels_used += 1

        self.roi: tuple[int, int, int, int] = (x0, y0, rw, rh)
        if image_size is None:
            image_size = (w, h)
        if not (
            isinstance(image_size, tuple | list)
            and len(image_size) == 2
            and all(_is_int(v) and v >= _MIN_TEMPLATE_SIDE_PX for v in image_size)
        ):
            raise ConfigError(
                f"HomographyTracker.image_size: expected (width, height) integers >= "
                f"{_MIN_TEMPLATE_SIDE_PX}, got {image_size!r}"
            )
        self.image_shape: tuple[int, int] = (int(image_size[1]), int(image_size[0]))
        self.levels = int(levels)
        self.levels_used = levels_used
        self.iterations = int(iterations)
        self.eps = float(eps)
        self.min_correlation = float(min_correlation)
        self.max_scale = float(max_scale)
        self.gauss_filt_size = int(gauss_filt_size)
        self.corners_ref_uv = np.array(
            [[x0, y0], [x0 + rw - 1, y0], [x0 + rw - 1, y0 + rh - 1], [x0, y0 + rh - 1]],
            dtype=float,
        )
        self._criteria = (
            self._cv2.TERM_CRITERIA_COUNT | self._cv2.TERM_CRITERIA_EPS,
            self.iterations,
            self.eps,
        )
        # The templates are cut from the blurred reference pyramid (see _template_box);
        # _T_ref_tpl[l] maps template-l pixels to level-0 reference pixels.
        self._templates: list[np.ndarray] = []
        self._T_ref_tpl: list[np.ndarray] = []
        for level, ref_l in enumerate(self._pyramid(ref)):
            s = 2**level
            xa, xb, ya, yb = _template_box(self.roi, level, half)
            self._templates.append(np.ascontiguousarray(ref_l[ya : yb + 1, xa : xb + 1]))
            self._T_ref_tpl.append(np.array([[s, 0.0, s * xa], [0.0, s, s * ya], [0.0, 0.0, 1.0]]))
        self._H = np.eye(3)
        self.n_lost = 0

    # -- state

    @property
    def H(self) -> np.ndarray:
        """The last good homography, reference -> current px, ``(3, 3)``: the next start."""
        return self._H.copy()

    def reset(self, H0: np.ndarray | None = None) -> None:
        """Restart the track from ``H0`` (reference -> current px, ``(3, 3)``) or the identity.

        Raises:
            InputError: ``H0`` is not a finite, invertible ``(3, 3)`` matrix with ``H0[2, 2] != 0``.
        """
        if H0 is None:
            self._H = np.eye(3)
        else:
            M = _as_homography("HomographyTracker.reset: H0", H0)
            if abs(M[2, 2]) < 1e-12 or abs(np.linalg.det(M / M[2, 2])) < 1e-12:
                raise InputError(
                    f"HomographyTracker.reset: H0 expected invertible with H0[2,2] != 0, got {M!r}"
                )
            self._H = M / M[2, 2]
        self.n_lost = 0

    def acquire(self, image: np.ndarray, H0: np.ndarray, *, search_px: int = 40) -> bool:
        """Find the patch near a predicted homography ``H0`` and start the track there.

        ECC converges from a few pixels off at its coarsest level; a start
        predicted from elsewhere (a tracked hand) can be tens of pixels off.
        This warps the template by ``H0`` into the image (its predicted
        appearance), finds the translation within ``search_px`` that maximises
        its normalised cross-correlation with ``image`` (``cv2.matchTemplate``,
        ``TM_CCOEFF_NORMED``), restarts the track from ``H0`` shifted by it and
        runs :meth:`track` on ``image``.

        Returns:
            True when that first track is good; otherwise the tracker is left
            reset to the shifted ``H0`` (or ``H0``) and False is returned.

        Raises:
            InputError: a malformed ``H0`` or image (as :meth:`reset`, :meth:`track`).
        """
        cv2 = self._cv2
        if not (_is_int(search_px) and search_px >= 0):
            raise ConfigError(
                f"HomographyTracker.acquire: search_px expected an integer >= 0, got {search_px!r}"
            )
        self.reset(H0)
        img = self._gray("image", image)
        if img.shape != self.image_shape:
            raise InputError(
                f"HomographyTracker.acquire: image expected {self.image_shape} (height, width "
                f"of the tracker's image_size), got {img.shape}"
            )
        H = self._H
        corners = features_from_homography(H, self.corners_ref_uv)
        h, w = self.image_shape
        x0, y0 = np.floor(corners.min(axis=0)).astype(int)
        x1, y1 = np.ceil(corners.max(axis=0)).astype(int)
        inner_x0, inner_y0 = max(x0, 0), max(y0, 0)
        inner_x1, inner_y1 = min(x1, w - 1), min(y1, h - 1)
        if search_px > 0 and inner_x1 - inner_x0 >= 8 and inner_y1 - inner_y0 >= 8:
            # The predicted appearance of the patch, where H0 puts it, as a template.
            warped = cv2.warpPerspective(self._reference_gray, H, (w, h), flags=cv2.INTER_LINEAR)
            mask = cv2.warpPerspective(self._patch_mask, H, (w, h), flags=cv2.INTER_NEAREST)
            ys, xs = np.nonzero(mask)
            if xs.size > 64:
                bx0, bx1, by0, by1 = xs.min(), xs.max(), ys.min(), ys.max()
                patch = warped[by0 : by1 + 1, bx0 : bx1 + 1]
                sx0, sy0 = max(bx0 - search_px, 0), max(by0 - search_px, 0)
                sx1, sy1 = min(bx1 + search_px, w - 1), min(by1 + search_px, h - 1)
                window = img[sy0 : sy1 + 1, sx0 : sx1 + 1]
                if window.shape[0] >= patch.shape[0] and window.shape[1] >= patch.shape[1]:
                    score = cv2.matchTemplate(window, patch, cv2.TM_CCOEFF_NORMED)
                    _, _, _, (mx, my) = cv2.minMaxLoc(score)
                    dx, dy = float(sx0 + mx - bx0), float(sy0 + my - by0)
                    self._H = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]]) @ H
        return self.track(image).ok

    # -- one frame

    def track(self, image: np.ndarray) -> TrackResult:
        """Estimate the homography of the reference patch into ``image``.

        Args:
            image: the current frame, the reference image's height and width;
                grayscale, BGR or BGRA; ``uint8``, ``uint16`` or float.

        Returns:
            The :class:`TrackResult`; on a lost track ``ok`` is False with the reason.

        Raises:
            InputError: an empty or malformed image, or one whose size differs
                from the reference image's.
        """
        cv2 = self._cv2
        img = self._gray("image", image)
        if img.shape != self.image_shape:
            raise InputError(
                f"HomographyTracker.track: image expected {self.image_shape} (height, width "
                f"of the tracker's image_size), got {img.shape}"
            )
        images = self._pyramid(img)
        H = self._H
        correlation = math.nan
        for level in range(self.levels_used - 1, -1, -1):
            s = 2.0**level
            to_level = np.diag([1 / s, 1 / s, 1.0])  # level-0 pixels -> level-l pixels
            T = self._T_ref_tpl[level]
            W = (to_level @ H @ T).astype(np.float32)  # template pixels -> current level-l pixels
            try:
                correlation, W = cv2.findTransformECC(
                    self._templates[level],
                    images[level],
                    W,
                    cv2.MOTION_HOMOGRAPHY,
                    self._criteria,
                    None,
                    1,  # the pyramid is blurred already
                )
            except cv2.error as exc:
                return self._lost(f"ECC failed at pyramid level {level}: {_one_line(exc)}")
            H = np.diag([s, s, 1.0]) @ np.asarray(W, dtype=float) @ np.linalg.inv(T)
        correlation = float(correlation)
        if not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
            return self._lost("degenerate homography: non-finite entries", correlation)
        H = H / H[2, 2]
        if not correlation >= self.min_correlation:
            return self._lost(
                f"low correlation: {correlation:.3f} < min_correlation {self.min_correlation:.3f}",
                correlation,
            )
        h, w = self.image_shape
        problem = homography_problem(H, self.corners_ref_uv, (w, h), max_scale=self.max_scale)
        if problem:
            return self._lost(problem, correlation)
        self._H = H
        corners = features_from_homography(H, self.corners_ref_uv)
        return TrackResult(H.copy(), correlation, ok=True, reason="", corners_uv=corners)

    # -- internals

    def _lost(self, reason: str, correlation: float = math.nan) -> TrackResult:
        self.n_lost += 1
        return TrackResult(
            H=np.full((3, 3), np.nan),
            correlation=float(correlation),
            ok=False,
            reason=reason,
            corners_uv=np.full((4, 2), np.nan),
        )

    def _pyramid(self, img: np.ndarray) -> list[np.ndarray]:
        """``img`` halved ``levels_used - 1`` times, each level blurred by ``gauss_filt_size``."""
        cv2 = self._cv2
        levels = [img]
        for _ in range(1, self.levels_used):
            levels.append(cv2.pyrDown(levels[-1]))
        k = self.gauss_filt_size
        return levels if k == 1 else [cv2.GaussianBlur(level, (k, k), 0) for level in levels]

    def _gray(self, name: str, image: np.ndarray) -> np.ndarray:
        """``image`` as a C-contiguous float32 grayscale ``(h, w)`` array."""
        a = np.asarray(image)
        if a.size == 0:
            raise InputError(f"HomographyTracker: {name} is empty (shape {a.shape})")
        if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
            raise InputError(
                f"HomographyTracker: {name} expected a uint8, uint16 or float image, got {a.dtype}"
            )
        if a.ndim == 3 and a.shape[2] == 1:
            a = a[:, :, 0]
        if a.ndim == 2:
            g = np.ascontiguousarray(a, dtype=np.float32)
        elif a.ndim == 3 and a.shape[2] in (3, 4):
            code = self._cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else self._cv2.COLOR_BGRA2GRAY
            g = self._cv2.cvtColor(np.ascontiguousarray(a, dtype=np.float32), code)
        else:
            raise InputError(
                f"HomographyTracker: {name} expected shape (h, w), (h, w, 3) BGR or "
                f"(h, w, 4) BGRA, got {a.shape}"
            )
        if not np.all(np.isfinite(g)):
            raise InputError(f"HomographyTracker: {name} has non-finite values")
        return g


def _template_box(
    roi: tuple[int, int, int, int], level: int, half: int
) -> tuple[int, int, int, int]:
    """The template of pyramid ``level``: inclusive pixel bounds ``(xa, xb, ya, yb)`` there.

    The template keeps the level's pixels whose blurred values depend on patch
    pixels only: a pyramid pixel of level ``l`` sits at level-0 pixel ``2^l i``
    and mixes level-0 pixels within ``2 (2^l - 1)`` (the 5-tap kernel of each
    ``pyrDown``) plus ``half 2^l`` (the final ``gauss_filt_size`` blur) of it.
    Cutting the template from the blurred reference image, and not blurring a
    cut-out, keeps its border from being reflected; keeping clear of the
    patch's edge keeps what surrounds the patch (which moves differently) out.
    Both bias the estimate: by 0.15-0.4 px on a patch cut exactly around a
    textured face on a textured background, against 0.01-0.02 px with them.
    """
    x0, y0, rw, rh = roi
    s = 2**level
    margin = 2 * (s - 1) + half * s  # level-0 px
    xa, xb = math.ceil((x0 + margin) / s), math.floor((x0 + rw - 1 - margin) / s)
    ya, yb = math.ceil((y0 + margin) / s), math.floor((y0 + rh - 1 - margin) / s)
    return xa, xb, ya, yb


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 300 else text[:297] + "..."
