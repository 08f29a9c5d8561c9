"""``handoverkit.jit.Layout`` and ``Packer``: the packed inputs of the compiled kernels."""

from __future__ import annotations

import numpy as np
import pytest

from handoverkit import jit

LAYOUT = jit.Layout(
    state=(("J", (6, "n")), ("twist", (6,)), ("M", ("n", "n"))),
    params=(("zeta", ()), ("kv", (6,)), ("q_null", ("n",))),
)


def test_layout_offsets_sizes_and_views():
    at = LAYOUT.offsets(n=2)
    np.testing.assert_array_equal(at, [0, 12, 18, 0, 1, 7])
    assert at.dtype == np.int64 and len(LAYOUT) == 6
    assert LAYOUT.size("state", n=2) == 22 and LAYOUT.size("params", n=2) == 9
    assert LAYOUT.fields("params") == ("zeta", "kv", "q_null")
    assert LAYOUT.index("M") == 2 and LAYOUT.shape("J", n=3) == (6, 3)
    params = np.arange(9.0)
    v = LAYOUT.views("params", params, at, n=2)
    assert v["zeta"].shape == () and v["zeta"] == 0.0
    np.testing.assert_array_equal(v["q_null"], [7.0, 8.0])
    v["kv"][:] = -1.0  # views, not copies
    assert params[1:7].tolist() == [-1.0] * 6
    at[LAYOUT.index("q_null")] = -1
    assert "q_null" not in LAYOUT.views("params", params, at, n=2)  # absent
    with pytest.raises(ValueError, match="repeat"):
        jit.Layout(a=(("x", ()),), b=(("x", (2,)),))


def _packer(n: int = 2) -> tuple[jit.Packer, np.ndarray]:
    at = LAYOUT.offsets(n=n)
    return jit.Packer(LAYOUT, "state", at, optional=("M",), n=n), at


def test_views_of_one_buffer_are_handed_over_without_a_copy():
    buf = np.zeros(40)
    J, twist, M = buf[2:14].reshape(6, 2), buf[20:26], buf[30:34].reshape(2, 2)
    packer, at = _packer()
    vec = packer.pack((J, twist, M))
    assert vec is not None and vec.base is buf
    assert at[:3].tolist() == [2, 20, 30] and at[3:].tolist() == [0, 1, 7]  # params untouched
    buf[20] = 5.0  # the caller writes its buffer: the kernel reads the new value
    assert packer.pack((J, twist, M)) is vec and vec[at[1]] == 5.0
    assert packer.pack((J, twist, None)) is not None and at[2] == -1  # M optional


def test_separate_arrays_are_copied_on_every_call():
    rng = np.random.default_rng(0)
    J, twist, M = rng.normal(size=(6, 2)), rng.normal(size=6), rng.normal(size=(2, 2))
    packer, at = _packer()
    vec = packer.pack((J, twist, M))
    assert vec is not None
    twist[0] = 42.0  # the same object, changed in place: copied again
    assert packer.pack((J, twist, M)) is vec
    views = LAYOUT.views("state", vec, at, n=2)
    for name, a in (("J", J), ("twist", twist), ("M", M)):
        np.testing.assert_array_equal(views[name], a)
    strided = np.repeat(twist, 2)[::2]  # a view, but not contiguous: copied
    assert packer.pack((J, strided, M)) is vec and views["twist"][0] == 42.0


@pytest.mark.parametrize(
    "bad",
    [
        (np.zeros((6, 3)), np.zeros(6), None),  # wrong shape
        (np.zeros((6, 2), dtype=np.float32), np.zeros(6), None),  # wrong dtype
        (np.zeros((6, 2)).tolist(), np.zeros(6), None),  # not an array
        (np.zeros((6, 2)), None, None),  # a required field missing
        (np.zeros((6, 2)), np.zeros(6)),  # too few
    ],
)
def test_arrays_it_cannot_take_return_none_and_write_nothing(bad):
    packer, at = _packer()
    before = at.copy()
    assert packer.pack(bad) is None
    np.testing.assert_array_equal(at, before)
