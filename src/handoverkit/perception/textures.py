"""Procedural textures for the planar faces that visual servoing tracks (seed 004 II-B).

Seed 004 tracks a texture-rich planar face of each object (a box's side, a
bottle's label) against a reference image. Nothing here is downloaded: a
face's texture is generated from a seed (:func:`face_texture`), so the
simulated object and the controller's template are the same image, as a lab's
printed label and its scan are.

:class:`TexturedFace` says where that face is on the object and how the
texture lies on it; :func:`textured_face` gives it for an
:class:`~handoverkit.objects.ObjectSpec`. Only boxes have one: their ``-x``
face, the one turned toward a robot that comes from ``-x`` (the object frame
of :mod:`handoverkit.objects`), and the same texture turned half a turn on the
``+x`` face, so an upright box shows it to either side.

Texture pixels map to the face as an image seen from outside: pixel column
``c`` and row ``r`` of a ``(h, w)`` texture (pixel centres at integers) sit at
``centre + u_axis ((c + 0.5) / w - 0.5) width_m + v_axis ((r + 0.5) / h - 0.5)
height_m`` in the object frame (:meth:`TexturedFace.point_of_pixel`), with
``u_axis`` to the right and ``v_axis`` down for a viewer facing the face.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.objects import ObjectSpec

__all__ = ["PIXELS_PER_M", "TexturedFace", "face_texture", "textured_face"]

PIXELS_PER_M = 2000.0
"""Texture resolution, px/m (0.5 mm a pixel: about what a D435i's colour image
resolves at 0.15 m at 320x240, so the tracker's template and the view match in
scale near the grasp)."""


def _is_int(x: object) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool)


def face_texture(seed: int, width_px: int, height_px: int) -> np.ndarray:
    """A seeded, texture-rich RGB image ``(height_px, width_px, 3)`` uint8.

    Blobs at four scales (smoothed white noise, 3 to 24 px, summed with equal
    weight) give every level of a tracker's image pyramid contrast, and a few
    dozen filled discs and bars give it corners; each colour channel draws its
    own noise. Deterministic in ``seed`` and the size alone.

    Raises:
        ConfigError: a size below 16 px or a seed that is not an integer >= 0.
    """
    if not (_is_int(seed) and seed >= 0):
        raise ConfigError(f"face_texture.seed: expected an integer >= 0, got {seed!r}")
    for name, v in (("width_px", width_px), ("height_px", height_px)):
        if not (_is_int(v) and v >= 16):
            raise ConfigError(f"face_texture.{name}: expected an integer >= 16, got {v!r}")
    h, w = int(height_px), int(width_px)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7E47]))
    img = np.zeros((h, w, 3))
    for sigma in (3.0, 6.0, 12.0, 24.0):
        noise = rng.standard_normal((h, w, 3))
        img += _normalise(_blur(noise, sigma))
    img /= 4.0
    rr, cc = np.mgrid[0:h, 0:w]
    for _ in range(max(8, (h * w) // 2000)):
        colour = rng.uniform(-1.0, 1.0, 3)
        r0, c0 = rng.uniform(0, h), rng.uniform(0, w)
        size = rng.uniform(3.0, 0.12 * min(h, w) + 3.0)
        if rng.random() < 0.5:
            mask = (rr - r0) ** 2 + (cc - c0) ** 2 < size**2
        else:
            mask = (np.abs(rr - r0) < size) & (np.abs(cc - c0) < 0.3 * size)
        img[mask] = colour
    out = np.clip(127.5 + 110.0 * img, 0, 255)
    return out.astype(np.uint8)


def _blur(a: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian blur along the first two axes (wrapping at the edges)."""
    n = math.ceil(3 * sigma)
    k = np.exp(-0.5 * (np.arange(-n, n + 1) / sigma) ** 2)
    k /= k.sum()
    out = a
    for axis in (0, 1):
        out = sum(w * np.roll(out, s, axis=axis) for s, w in zip(range(-n, n + 1), k, strict=True))
    return np.asarray(out)


def _normalise(a: np.ndarray) -> np.ndarray:
    s = a.std(axis=(0, 1), keepdims=True)
    return (a - a.mean(axis=(0, 1), keepdims=True)) / np.where(s > 0, s, 1.0)


@dataclass(frozen=True, slots=True, eq=False)
class TexturedFace:
    """A planar face of an object and the texture on it (module docstring).

    Attributes:
        centre: the face's centre in the object frame, ``(3,)``, m.
        normal: its outward unit normal, object frame, ``(3,)``.
        u_axis: unit vector along the texture's rows (right, seen from outside), ``(3,)``.
        v_axis: unit vector down its columns, ``(3,)``; ``u_axis x v_axis = -normal``.
        width_m: extent along ``u_axis``, m; ``height_m`` along ``v_axis``.
        seed: the texture's seed (:func:`face_texture`).
    """

    centre: np.ndarray
    normal: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    width_m: float
    height_m: float
    seed: int = 0

    @property
    def size_px(self) -> tuple[int, int]:
        """``(width_px, height_px)`` of the texture at :data:`PIXELS_PER_M`."""
        return (
            max(16, round(self.width_m * PIXELS_PER_M)),
            max(16, round(self.height_m * PIXELS_PER_M)),
        )

    def texture(self) -> np.ndarray:
        """The face's texture, ``(height_px, width_px, 3)`` uint8."""
        w, h = self.size_px
        return face_texture(self.seed, w, h)

    def point_of_pixel(self, uv: np.ndarray) -> np.ndarray:
        """Object-frame points ``(..., 3)`` of texture pixels ``uv`` (column, row), ``(..., 2)``."""
        w, h = self.size_px
        q = np.asarray(uv, dtype=float)
        a = (q[..., 0:1] + 0.5) / w - 0.5
        b = (q[..., 1:2] + 0.5) / h - 0.5
        return self.centre + a * self.width_m * self.u_axis + b * self.height_m * self.v_axis

    def homography_to_camera(
        self, K: np.ndarray, R_cam_obj: np.ndarray, p_cam_obj: np.ndarray
    ) -> np.ndarray:
        """The homography from texture pixels to image pixels for an object pose in the camera.

        ``x_cam = R_cam_obj x_obj + p_cam_obj``; the image pixel of texture pixel
        ``(c, r)`` is ``H [c, r, 1]`` (divided by its third entry), with the
        pinhole matrix ``K`` ``(3, 3)``. Returned normalised to ``H[2, 2] = 1``.
        """
        w, h = self.size_px
        # Object-frame point of texture pixel (c, r): A [c, r, 1].
        A = np.column_stack(
            (
                self.u_axis * self.width_m / w,
                self.v_axis * self.height_m / h,
                self.point_of_pixel(np.zeros(2)),
            )
        )
        R = np.asarray(R_cam_obj, dtype=float)
        G = R @ A
        G[:, 2] += np.asarray(p_cam_obj, dtype=float)
        H = np.asarray(K, dtype=float) @ G
        return H / H[2, 2]

    def turned(self) -> TexturedFace:
        """The same texture on the opposite face (a half turn about the object's ``z``)."""
        flip = np.array([-1.0, -1.0, 1.0])
        return TexturedFace(
            self.centre * flip,
            self.normal * flip,
            self.u_axis * flip,
            self.v_axis * flip,
            self.width_m,
            self.height_m,
            self.seed,
        )


def textured_face(obj: ObjectSpec, seed: int = 0) -> TexturedFace | None:
    """The face of ``obj`` that carries its tracking texture (the ``-x`` side of a box), or None.

    Only a box's primary part has a planar side; a cylinder's label is curved
    and a capsule has none, so they get ``None`` (vision runs refuse them).
    """
    if obj.geometry != "box":
        return None
    lx, ly, lz = (float(v) for v in obj.size_m)
    return TexturedFace(
        centre=np.array([-lx / 2.0, 0.0, 0.0]),
        normal=np.array([-1.0, 0.0, 0.0]),
        u_axis=np.array([0.0, -1.0, 0.0]),
        v_axis=np.array([0.0, 0.0, -1.0]),
        width_m=ly,
        height_m=lz,
        seed=int(seed),
    )
