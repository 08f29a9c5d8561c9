"""Procedural face textures and the texture-pixel -> face mapping (perception/textures.py)."""

from __future__ import annotations

import numpy as np
import pytest

from handoverkit.errors import ConfigError
from handoverkit.objects import OBJECTS
from handoverkit.perception.textures import PIXELS_PER_M, face_texture, textured_face


def test_the_texture_is_seeded_and_rich():
    a, b = face_texture(3, 64, 48), face_texture(3, 64, 48)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (48, 64, 3) and a.dtype == np.uint8
    assert not np.array_equal(a, face_texture(4, 64, 48))
    assert a.std() > 30  # contrast for ZNCC at every pyramid level
    gray = a.mean(axis=2)
    coarse = gray.reshape(12, 4, 16, 4).mean(axis=(1, 3))  # a 4x-down level
    assert coarse.std() > 10


@pytest.mark.parametrize("bad", [{"seed": -1}, {"seed": 1.5}, {"width_px": 8}, {"height_px": True}])
def test_bad_texture_sizes_and_seeds_are_refused(bad):
    kw = {"seed": 0, "width_px": 32, "height_px": 32, **bad}
    with pytest.raises(ConfigError):
        face_texture(**kw)


def test_a_box_has_its_face_toward_minus_x_and_nothing_else_has_one():
    box = OBJECTS["box-large"]
    f = textured_face(box)
    lx, ly, lz = box.size_m
    np.testing.assert_allclose(f.centre, [-lx / 2, 0, 0])
    np.testing.assert_allclose(np.cross(f.u_axis, f.v_axis), -f.normal)
    assert (f.width_m, f.height_m) == (ly, lz)
    assert f.size_px == (round(ly * PIXELS_PER_M), round(lz * PIXELS_PER_M))
    assert PIXELS_PER_M == 2000.0
    for name in ("bottle", "hammer"):
        assert textured_face(OBJECTS[name]) is None


def test_pixel_corners_map_to_the_face_corners():
    f = textured_face(OBJECTS["box-large"])
    w, h = f.size_px
    # Pixel edges (centres at integers): -0.5 and w - 0.5 are the face's edges.
    corners = f.point_of_pixel(np.array([[-0.5, -0.5], [w - 0.5, h - 0.5]]))
    lx, ly, lz = OBJECTS["box-large"].size_m
    # Top-left seen from -x (u right = -y, v down = -z): +y, +z; bottom-right: -y, -z.
    np.testing.assert_allclose(corners[0], [-lx / 2, ly / 2, lz / 2], atol=1e-12)
    np.testing.assert_allclose(corners[1], [-lx / 2, -ly / 2, -lz / 2], atol=1e-12)


def test_the_homography_projects_like_the_pinhole_model():
    f = textured_face(OBJECTS["box-small"])
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    R = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # camera looks along +x
    R = R @ np.array([[np.cos(0.2), -np.sin(0.2), 0], [np.sin(0.2), np.cos(0.2), 0], [0, 0, 1]])
    p = np.array([0.01, -0.02, 0.25])
    H = f.homography_to_camera(K, R, p)
    uv = np.array([[3.0, 5.0], [40.0, 100.0], [80.0, 200.0]])
    x = (R @ f.point_of_pixel(uv).T).T + p
    expected = (K @ x.T).T
    expected = expected[:, :2] / expected[:, 2:]
    got = (H @ np.column_stack((uv, np.ones(3))).T).T
    np.testing.assert_allclose(got[:, :2] / got[:, 2:], expected, atol=1e-9)


def test_the_turned_face_is_the_half_turn():
    f = textured_face(OBJECTS["box-large"])
    g = f.turned()
    uv = np.array([[10.0, 20.0]])
    p, q = f.point_of_pixel(uv)[0], g.point_of_pixel(uv)[0]
    np.testing.assert_allclose(q, [-p[0], -p[1], p[2]])
    np.testing.assert_allclose(g.normal, [1.0, 0.0, 0.0])
