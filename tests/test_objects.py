"""Objects: the registry builds as free bodies with exact mass properties; validation; TOML."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from handoverkit.errors import ConfigError, FileFormatError, MissingFileError, PhysicsError
from handoverkit.objects import (
    OBJECTS,
    ObjectPart,
    ObjectSpec,
    get_object,
    load_objects_toml,
    object_from_dict,
)
from handoverkit.sim.objects import add_object


def _world(obj: ObjectSpec, pos: tuple[float, float, float]) -> tuple:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1])
    handles = add_object(spec, obj, pos=pos)
    model = spec.compile()
    return model, mujoco.MjData(model), handles


def _height(obj: ObjectSpec) -> float:
    return obj.size_m[2] if obj.geometry == "box" else obj.size_m[1]


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_registry_object_is_free_body_with_exact_mass_properties(name: str) -> None:
    obj = OBJECTS[name]
    model, _, h = _world(obj, (0.0, 0.0, 0.5))
    b = h.body_id(model)
    # Free joint, no weld or other equality constraint anywhere.
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, h.joint)
    assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
    assert model.jnt_bodyid[j] == b
    assert model.neq == 0
    assert model.body_mass[b] == pytest.approx(obj.mass_kg, rel=1e-12)
    np.testing.assert_allclose(model.body_ipos[b], obj.p_obj_com, atol=1e-12)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.body_iquat[b])
    R = R.reshape(3, 3)
    np.testing.assert_allclose(R @ np.diag(model.body_inertia[b]) @ R.T, obj.inertia, atol=1e-10)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, h.site_com)
    np.testing.assert_allclose(model.site_pos[site], obj.p_obj_com, atol=1e-12)
    for gid in h.geom_ids(model):
        np.testing.assert_allclose(model.geom_friction[gid], obj.friction)
        assert model.geom_condim[gid] == obj.condim
        assert model.geom_priority[gid] == 1


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_registry_object_drops_and_comes_to_rest(name: str) -> None:
    obj = OBJECTS[name]
    h0 = 0.5 * _height(obj)
    model, data, h = _world(obj, (0.0, 0.0, h0 + 0.03))
    qv = h.qpos_adr(model)
    for _ in range(1500):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert np.max(np.abs(data.qvel)) < 5e-3, "still moving after 1.5 s"
    if name != "hammer":  # the hammer, head up on a round tip, is free to topple
        # Upright, standing on its base: the origin rests half its height up.
        assert data.qpos[qv + 2] == pytest.approx(h0, abs=1e-3)
        z_axis = data.xmat[h.body_id(model)].reshape(3, 3)[:, 2]
        assert z_axis[2] > 0.999
    else:
        assert data.xipos[h.body_id(model)][2] > 0.0


def test_weight_and_grip_width() -> None:
    b = get_object("bottle")
    assert b.mass_kg == 0.556  # seed 000 VI-2
    assert b.weight_N == pytest.approx(0.556 * 9.81)
    assert b.grip_width_m == pytest.approx(0.07)
    assert get_object("handle").mass_kg == pytest.approx(2 * 0.28)  # seed 000 IV
    assert get_object("hammer").mass_kg == 0.3  # seed 001
    assert get_object("box-large").grip_width_m == pytest.approx(0.07)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_grasp_points_leave_room_for_two_hands(name: str) -> None:
    obj = OBJECTS[name]
    g, r = obj.grasp_offset(True), obj.grasp_offset(False)
    # Giver above receiver, far enough apart for two ~4 cm tall pads plus margin.
    assert g[2] - r[2] >= 0.06
    half = 0.5 * _height(obj)
    assert abs(g[2]) < half and abs(r[2]) < half
    # Both hands fit across the grip: a Franka Hand opens 0.08 m.
    assert obj.grip_width_m <= 0.075


def test_derived_inertia_of_solid_cylinder_matches_formula() -> None:
    m, r, L = 0.556, 0.035, 0.22
    J = get_object("bottle").inertia
    np.testing.assert_allclose(
        np.diag(J), [m * (3 * r * r + L * L) / 12, m * (3 * r * r + L * L) / 12, m * r * r / 2]
    )
    np.testing.assert_allclose(J - np.diag(np.diag(J)), 0.0)


def test_derived_com_and_inertia_of_composite_hammer() -> None:
    hammer = get_object("hammer")
    # Head 0.18 kg at z = 0.162, handle 0.12 kg at 0: CoM offset along z only.
    np.testing.assert_allclose(hammer.com, [0.0, 0.0, 0.18 * 0.162 / 0.3], atol=1e-12)
    # Parallel-axis check about x: head box + capsule handle, each shifted to the CoM.
    head = ObjectPart("box", (0.10, 0.026, 0.028), (0.0, 0.0, 0.162), mass_kg=0.18)
    handle = ObjectPart("capsule", (0.014, 0.30), mass_kg=0.12)
    c = hammer.com[2]
    ixx = (
        head.inertia_about_centre(0.18)[0, 0]
        + 0.18 * (0.162 - c) ** 2
        + handle.inertia_about_centre(0.12)[0, 0]
        + 0.12 * c**2
    )
    assert hammer.inertia[0, 0] == pytest.approx(ixx, rel=1e-12)


def test_capsule_inertia_tends_to_cylinder_for_a_long_thin_capsule() -> None:
    caps = ObjectPart("capsule", (0.001, 1.0)).inertia_about_centre(1.0)
    cyl = ObjectPart("cylinder", (0.001, 1.0)).inertia_about_centre(1.0)
    np.testing.assert_allclose(np.diag(caps), np.diag(cyl), rtol=1e-2)


def test_empty_bottle_has_thin_shell_inertia() -> None:
    full, empty = get_object("bottle-full"), get_object("bottle-empty")
    # Same shape; a shell's mass sits at the radius: I_z / m larger than the solid's r^2 / 2.
    r = empty.size_m[0]
    assert empty.inertia[2, 2] / empty.mass_kg > 0.5 * r * r
    assert full.inertia[2, 2] / full.mass_kg == pytest.approx(0.5 * r * r)


@pytest.mark.parametrize("mass", [0.0, -0.5, math.nan, math.inf])
def test_non_positive_or_non_finite_mass_raises_physics_error(mass: float) -> None:
    with pytest.raises(PhysicsError, match="mass_kg"):
        ObjectSpec(name="x", mass_kg=mass)


@pytest.mark.parametrize(
    ("inertia", "match"),
    [
        (((1e-3, 0, 0), (0, 1e-3, 0), (0, 0, 3e-3)), "triangle"),
        (((1e-3, 0, 0), (0, -1e-3, 0), (0, 0, 1e-3)), "positive-definite"),
        (((1e-3, 5e-4, 0), (0, 1e-3, 0), (0, 0, 1e-3)), "symmetric"),
        (((1e-3, 0), (0, 1e-3)), "shape"),
    ],
)
def test_bad_inertia_raises_physics_error(inertia: object, match: str) -> None:
    with pytest.raises(PhysicsError, match=match):
        ObjectSpec(name="x", mass_kg=0.5, inertia_com=inertia)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"geometry": "sphere"}, "geometry"),
        ({"size_m": (0.03,)}, "size_m"),
        ({"size_m": (0.03, -0.2)}, "size_m"),
        ({"geometry": "capsule", "size_m": (0.05, 0.08)}, "capsule"),
        ({"condim": 3}, "condim"),
        ({"friction": (0.0, 0.005, 0.0001)}, "friction"),
        ({"axis": "w"}, "axis"),
        ({"grasp_offset_giver": (0.0, 0.1)}, "grasp_offset_giver"),
    ],
)
def test_bad_fields_raise_config_error(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ObjectSpec(name="x", **kwargs)


def test_part_masses_must_fit_the_total() -> None:
    with pytest.raises(PhysicsError, match="part masses"):
        ObjectSpec(
            name="x",
            mass_kg=0.1,
            primary_mass_kg=0.08,
            parts=(ObjectPart("box", (0.01, 0.01, 0.01), mass_kg=0.05),),
        )


def test_get_object_unknown_lists_valid_names() -> None:
    with pytest.raises(ConfigError) as err:
        get_object("teapot")
    for name in OBJECTS:
        assert name in str(err.value)


def test_add_object_places_frame_and_sites() -> None:
    obj = get_object("bottle")
    q = (math.cos(0.3), 0.0, 0.0, math.sin(0.3))
    spec = mujoco.MjSpec()
    h = add_object(spec, obj, name="thing", pos=(0.6, 0.1, 1.0), quat=q)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xpos[h.body_id(model)], [0.6, 0.1, 1.0])
    np.testing.assert_allclose(data.xquat[h.body_id(model)], q, atol=1e-12)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "thing/grasp_receiver")
    np.testing.assert_allclose(data.site_xpos[sid], [0.6, 0.1, 1.0 - 0.05], atol=1e-12)
    with pytest.raises(ConfigError, match="quat"):
        add_object(mujoco.MjSpec(), obj, quat=(1.0, 1.0, 0.0, 0.0))


# --------------------------------------------------------------------------- TOML

_MUG = """
[object.mug]
mass_kg = 0.35
geometry = "cylinder"
size_m = [0.04, 0.10]
friction = [0.6, 0.005, 0.0001]
grasp_offset_giver = [0.0, 0.0, 0.03]
grasp_offset_receiver = [0.0, 0.0, -0.03]
description = "a mug"

[object.tool]
mass_kg = 0.4
geometry = "box"
size_m = [0.03, 0.03, 0.25]
inertia_com = [[2e-3, 0.0, 0.0], [0.0, 2e-3, 0.0], [0.0, 0.0, 6e-5]]
grasp_offset_giver = [0.0, 0.0, 0.08]
grasp_offset_receiver = [0.0, 0.0, -0.08]

[[object.tool.parts]]
geometry = "box"
size_m = [0.08, 0.03, 0.03]
p_obj_part = [0.0, 0.0, 0.14]
"""


def test_load_objects_toml_builds_user_objects(tmp_path: Path) -> None:
    path = tmp_path / "objects.toml"
    path.write_text(_MUG)
    objs = load_objects_toml(path)
    assert sorted(objs) == ["mug", "tool"]
    mug = objs["mug"]
    assert mug.name == "mug" and mug.mass_kg == 0.35 and mug.size_m == (0.04, 0.10)
    assert mug.friction == (0.6, 0.005, 0.0001)
    tool = objs["tool"]
    np.testing.assert_allclose(tool.inertia, np.diag([2e-3, 2e-3, 6e-5]))
    assert len(tool.parts) == 1 and tool.parts[0].p_obj_part == (0.0, 0.0, 0.14)
    # The user object is usable like a registry one.
    model, _, h = _world(tool, (0.0, 0.0, 0.2))
    assert model.body_mass[h.body_id(model)] == pytest.approx(0.4)
    assert get_object("mug", extra=objs) is mug


def test_load_objects_toml_errors(tmp_path: Path) -> None:
    with pytest.raises(MissingFileError, match="does not exist"):
        load_objects_toml(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[object.mug\nmass_kg = 1")
    with pytest.raises(FileFormatError, match="not valid TOML"):
        load_objects_toml(bad)
    empty = tmp_path / "empty.toml"
    empty.write_text("[thing]\na = 1\n")
    with pytest.raises(FileFormatError, match=r"\[object.NAME\]"):
        load_objects_toml(empty)
    neg = tmp_path / "neg.toml"
    neg.write_text(_MUG.replace("mass_kg = 0.35", "mass_kg = -0.35"))
    with pytest.raises(PhysicsError, match=r"object\.mug.*mass_kg"):
        load_objects_toml(neg)
    typo = tmp_path / "typo.toml"
    typo.write_text(_MUG.replace("friction =", "frction ="))
    with pytest.raises(ConfigError, match=r"object\.mug.*frction"):
        load_objects_toml(typo)
    part = tmp_path / "part.toml"
    part.write_text(_MUG.replace("p_obj_part = [0.0, 0.0, 0.14]", "p_obj_part = [0.0, 0.14]"))
    with pytest.raises(ConfigError, match=r"object\.tool\.parts\[0\].*p_obj_part"):
        load_objects_toml(part)


def test_object_from_dict_requires_core_keys() -> None:
    with pytest.raises(ConfigError, match="missing required key 'size_m'"):
        object_from_dict({"mass_kg": 1.0, "geometry": "box"}, name="x", where="cfg.objects.x")
    with pytest.raises(PhysicsError, match="inertia_com"):
        object_from_dict(
            {"mass_kg": 1.0, "geometry": "box", "size_m": [0.1, 0.1, 0.1], "inertia_com": [1, 2]},
            name="x",
        )


def test_half_extent_is_the_support_function():
    from handoverkit.objects import get_object

    box = get_object("box-large")
    assert box.half_extent_m((1, 0, 0)) == pytest.approx(box.size_m[0] / 2)
    assert box.half_extent_m((0, 0, 1)) == pytest.approx(box.size_m[2] / 2)
    d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    assert box.half_extent_m(d) == pytest.approx((box.size_m[0] + box.size_m[1]) / 2 / np.sqrt(2))
    bottle = get_object("bottle")
    r, length = bottle.size_m
    assert bottle.half_extent_m((0, 1, 0)) == pytest.approx(r)
    assert bottle.half_extent_m((0, 0, -1)) == pytest.approx(length / 2)
    hammer = get_object("hammer")
    assert hammer.half_extent_m((1, 0, 0)) == pytest.approx(hammer.size_m[0])
    assert hammer.half_extent_m((0, 0, 1)) == pytest.approx(hammer.size_m[1] / 2)


def test_grasp_standoff_keeps_a_palm_off_deep_objects():
    from handoverkit.objects import get_object

    x = (1.0, 0.0, 0.0)
    # A bottle (3.5 cm radius) fits a 5.3 cm palm clearance: no standoff.
    assert get_object("bottle").grasp_standoff_m(x, 0.053) == 0.0
    # The large box is 6 cm deep from its centre: stop 0.7 cm + 5 mm short.
    assert get_object("box-large").grasp_standoff_m(x, 0.053) == pytest.approx(0.012)


def test_scaled_object_is_heavier_or_more_slippery_with_the_same_shape() -> None:
    for name in ("bottle", "hammer"):
        obj = get_object(name)
        s = obj.scaled(mass=2.0, friction=0.5)
        assert s.mass_kg == pytest.approx(2.0 * obj.mass_kg)
        np.testing.assert_allclose(s.inertia, 2.0 * obj.inertia)
        np.testing.assert_allclose(s.com, obj.com)  # every mass scales: the CoM stays
        assert s.friction == pytest.approx((0.5 * obj.friction[0], *obj.friction[1:]))
        assert s.size_m == obj.size_m and s.grasp_offset_giver == obj.grasp_offset_giver
    assert obj.scaled() is obj
    for bad in (0.0, -1.0, math.nan, True):
        with pytest.raises(ConfigError, match="number > 0"):
            obj.scaled(mass=bad)


def test_a_robustness_world_simulates_the_scaled_object_and_tells_the_parties_the_named() -> None:
    from handoverkit.runner import build_world
    from handoverkit.scenario import ScenarioConfig

    cfg = ScenarioConfig(scenario="r2h", object_mass_scale=2.0, object_friction_scale=0.5)
    world = build_world(cfg)
    bottle = get_object("bottle")
    assert world.scene.object_spec.mass_kg == pytest.approx(2.0 * bottle.mass_kg)
    robot, person = world.giver.party, world.receiver.party
    assert robot.context.object == bottle and person.obj == bottle
    for bad in (0.0, -2.0, math.inf, 100.0):
        with pytest.raises(ConfigError, match="object_mass_scale"):
            ScenarioConfig(object_mass_scale=bad)
