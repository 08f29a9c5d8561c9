"""Seed 000's demonstrations: processing with known answers, CSV, errors, recording, resume.

Most recording tests inject a fake trial runner (module-level, so worker
processes can unpickle it) that writes a small hand-built trial; one test
records two real h2h trials through the command line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from handoverkit.cli import main
from handoverkit.errors import ConfigError, FileFormatError, InputError, MissingFileError
from handoverkit.learning import demos
from handoverkit.learning.demos import (
    DIRECTION_PLUS_X,
    HOLD_VERTICAL,
    INDEX_FILE,
    TOPIC_ALPHA_G,
    TOPIC_U_INT,
    DemoConfig,
    DemoTrialSpec,
    ProcessedDemo,
    RawDemo,
    demo_from_trial,
    load_csv,
    load_demo,
    load_demos,
    load_index,
    process,
    record_demos,
    write_csv,
)
from handoverkit.recording import write_trial
from handoverkit.spatial import axis_angle_from_quat, quat_from_axis_angle, quat_mul, rotate
from handoverkit.trial import Trial

# --------------------------------------------------------------------------- a known demonstration

RATE_HZ = 200.0
T_END_S = 3.0
AXIS_G = np.array([0.0, 0.0, 1.0])  # world axis of the giver's rotation
AXIS_R = np.array([0.0, 0.6, 0.8])
Q0_R = quat_from_axis_angle(np.array([0.0, -np.pi / 2, 0.0]))  # the receiver's base orientation


def positions(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both hands on cubic polynomials, and their velocities (exact)."""
    p_g = np.column_stack((0.2 + 0.3 * t - 0.04 * t**2, 0.01 * t, 1.0 + 0.02 * t - 0.002 * t**3))
    v_g = np.column_stack((0.3 - 0.08 * t, np.full_like(t, 0.01), 0.02 - 0.006 * t**2))
    p_r = np.column_stack((1.1 - 0.25 * t + 0.02 * t**2, np.full_like(t, 0.03), 0.85 + 0.03 * t))
    v_r = np.column_stack((-0.25 + 0.04 * t, np.zeros_like(t), np.full_like(t, 0.03)))
    return p_g, v_g, p_r, v_r


def angles(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation angles about AXIS_G and AXIS_R, rad (constant rates 0.5 and -0.3 rad/s)."""
    return 0.2 + 0.5 * t, -0.1 - 0.3 * t


def orientations(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    th_g, th_r = angles(t)
    q_g = quat_from_axis_angle(th_g[:, None] * AXIS_G)
    q_r = quat_mul(quat_from_axis_angle(th_r[:, None] * AXIS_R), Q0_R)
    return np.asarray(q_g), np.asarray(q_r)


T_SHARE_S = (1.5, 2.8)  # the load share ramps from 1 to 0 between these times


def load_share(t: np.ndarray, between: tuple[float, float] = T_SHARE_S) -> np.ndarray:
    """1, a linear ramp to 0 between the two times, then 0."""
    t0, t1 = between
    return np.clip((t1 - t) / (t1 - t0), 0.0, 1.0)


def known_raw(
    t: np.ndarray | None = None,
    *,
    u_int: bool = True,
    between: tuple[float, float] = T_SHARE_S,
) -> RawDemo:
    if t is None:
        t = np.arange(round(T_END_S * RATE_HZ) + 1) / RATE_HZ
    p_g, _, p_r, _ = positions(t)
    q_g, q_r = orientations(t)
    a = load_share(t, between)
    u = np.column_stack((0.5 * t, -0.2 * t**2, np.zeros_like(t), np.zeros((len(t), 2)), 0.01 * t))
    return RawDemo(
        t_s=t,
        p_giver=p_g,
        q_giver=q_g,
        p_receiver=p_r,
        q_receiver=q_r,
        alpha_g=a,
        grip_giver_N=3.0 + 10.0 * a,
        grip_receiver_N=2.0 + 10.0 * (1.0 - a),
        u_int=u if u_int else None,
        source="known",
    )


def distance(t: np.ndarray) -> np.ndarray:
    p_g, _, p_r, _ = positions(t)
    return np.linalg.norm(p_g - p_r, axis=1)


def closest_time(t: np.ndarray) -> float:
    return float(t[np.argmin(distance(t))])


# --------------------------------------------------------------------------- processing


def test_processing_polynomials_gives_exact_relative_positions_and_velocities():
    raw = known_raw()
    demo = process(raw, closest_tol_m=0.0)
    t = raw.t_s
    p_g, v_g, p_r, v_r = positions(t)
    # the closest approach: the sample nearest the continuous minimum
    fine = np.linspace(0.0, T_END_S, 300_001)
    assert demo.t_ho_s == closest_time(t)
    assert abs(demo.t_ho_s - closest_time(fine)) <= 0.5 / RATE_HZ
    i = int(np.flatnonzero(t == demo.t_ho_s)[0])
    np.testing.assert_allclose(demo.p_giver_ho, p_g[i], atol=1e-10)
    np.testing.assert_allclose(demo.p_receiver_ho, p_r[i], atol=1e-10)
    # a cubic Savitzky-Golay fit is exact on cubics, the ends included
    np.testing.assert_allclose(demo.p_giver, p_g - p_g[i], atol=1e-10)
    np.testing.assert_allclose(demo.p_receiver, p_r - p_r[i], atol=1e-10)
    np.testing.assert_allclose(demo.v_giver, v_g, atol=1e-9)
    np.testing.assert_allclose(demo.v_receiver, v_r, atol=1e-9)
    np.testing.assert_allclose(demo.p_giver[i], 0.0, atol=1e-12)
    np.testing.assert_allclose(demo.u_int, raw.u_int, atol=1e-9)  # quadratic: exact
    assert demo.u_int_known and demo.source == "known" and demo.n == len(t)


def test_the_handover_is_where_the_hands_first_come_within_1_mm_while_sharing_the_load():
    raw = known_raw()
    t = raw.t_s
    d = distance(t)
    demo = process(raw)  # default tolerance: 1 mm
    assert demo.t_ho_s == t[np.flatnonzero(d <= d.min() + 1e-3)[0]]
    assert demo.t_ho_s < closest_time(t)
    # the hands pass closest after the load has moved (as a giver's opening hand may):
    # the handover is the closest approach while they shared it
    early = known_raw(between=(0.5, 1.2))
    band = (t > 0.5 + 0.05 * 0.7) & (t < 1.2 - 0.05 * 0.7)
    expected = t[band][np.argmin(d[band])]
    assert abs(process(early, closest_tol_m=0.0).t_ho_s - expected) <= 1.0 / RATE_HZ
    # never shared (alpha_g = 1 throughout): the closest approach over every sample
    held = RawDemo(**{**_fields(raw), "alpha_g": np.ones_like(t)})
    assert process(held, closest_tol_m=0.0).t_ho_s == closest_time(t)


def test_processing_gives_angular_velocity_and_orientations_relative_to_the_handover():
    raw = known_raw()
    demo = process(raw)
    t = raw.t_s
    np.testing.assert_allclose(demo.w_giver, np.tile(0.5 * AXIS_G, (len(t), 1)), atol=1e-5)
    np.testing.assert_allclose(demo.w_receiver, np.tile(-0.3 * AXIS_R, (len(t), 1)), atol=1e-5)
    th_g, th_r = angles(t)
    i = int(np.flatnonzero(t == demo.t_ho_s)[0])
    q_g, _ = orientations(t)
    np.testing.assert_allclose(demo.q_giver_ho, q_g[i], atol=1e-6)
    np.testing.assert_allclose(demo.q_giver[i], [1, 0, 0, 0], atol=1e-12)
    # q_ho^-1 q: the rotation since the handover, about the rotation axis in the hand frame
    rel_g = axis_angle_from_quat(demo.q_giver)
    np.testing.assert_allclose(rel_g, (th_g - th_g[i])[:, None] * AXIS_G, atol=1e-6)
    axis_r_hand = rotate(np.array([Q0_R[0], *(-Q0_R[1:])]), AXIS_R)
    rel_r = axis_angle_from_quat(demo.q_receiver)
    np.testing.assert_allclose(rel_r, (th_r - th_r[i])[:, None] * axis_r_hand, atol=1e-6)


def test_load_share_and_grips_are_smoothed_and_clipped():
    raw = known_raw()
    demo = process(raw)
    t = raw.t_s
    far = (np.abs(t - T_SHARE_S[0]) > 0.1) & (np.abs(t - T_SHARE_S[1]) > 0.1)  # not at a kink
    np.testing.assert_allclose(demo.alpha_g[far], load_share(t)[far], atol=1e-9)
    np.testing.assert_allclose(demo.grip_giver_N[far], 3.0 + 10.0 * load_share(t)[far], atol=1e-8)
    assert demo.alpha_g.min() >= 0.0 and demo.alpha_g.max() <= 1.0
    assert demo.alpha_g[0] == pytest.approx(1.0) and demo.alpha_g[-1] == pytest.approx(0.0)
    noisy = RawDemo(
        **{**_fields(raw), "grip_receiver_N": np.where(t > 2.5, -0.2, raw.grip_receiver_N)}
    )
    assert process(noisy).grip_receiver_N.min() >= 0.0  # sensor noise below zero is clipped


def _fields(raw: RawDemo) -> dict:
    names = ("t_s", "p_giver", "q_giver", "p_receiver", "q_receiver", "alpha_g")
    out = {n: getattr(raw, n) for n in names}
    out.update(grip_giver_N=raw.grip_giver_N, grip_receiver_N=raw.grip_receiver_N, u_int=raw.u_int)
    return out


def test_irregular_stamps_are_resampled_and_rate_hz_decimates_after_filtering():
    rng = np.random.default_rng(0)
    t = np.arange(601) / RATE_HZ
    t[1:-1] += rng.uniform(-0.3, 0.3, 599) / RATE_HZ  # tracker jitter
    demo = process(known_raw(t))
    steps = np.diff(demo.t_s)
    np.testing.assert_allclose(steps, steps[0], rtol=1e-9)  # uniform
    p_g, v_g, _, _ = positions(demo.t_s)
    i = int(np.argmin(np.abs(demo.t_s - demo.t_ho_s)))
    np.testing.assert_allclose(demo.p_giver, p_g - p_g[i], atol=1e-5)  # linear interpolation
    np.testing.assert_allclose(demo.v_giver, v_g, atol=1e-3)
    slow = process(known_raw(), rate_hz=50.0)
    np.testing.assert_allclose(np.diff(slow.t_s), 0.02, rtol=1e-9)
    d = distance(slow.t_s)
    assert slow.t_ho_s == slow.t_s[np.flatnonzero(d <= d.min() + 1e-3)[0]]
    p_g, v_g, _, _ = positions(slow.t_s)
    np.testing.assert_allclose(slow.v_giver, v_g, atol=1e-9)


def test_quaternion_sign_flips_do_not_change_the_result():
    raw = known_raw()
    flipped = raw.q_receiver.copy()
    flipped[::7] *= -1.0  # the same rotations, as a tracker may report them
    a = process(raw)
    b = process(RawDemo(**{**_fields(raw), "q_receiver": flipped}))
    np.testing.assert_allclose(b.w_receiver, a.w_receiver, atol=1e-12)
    np.testing.assert_allclose(np.abs(b.q_receiver[:, 0]), np.abs(a.q_receiver[:, 0]), atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"order": 0}, ConfigError, "order"),
        ({"window_s": -0.1}, ConfigError, "window_s"),
        ({"window_s": 10.0}, InputError, "longer than the series"),
        ({"rate_hz": 0.0}, ConfigError, "rate_hz"),
        ({"closest_tol_m": -1.0}, ConfigError, "closest_tol_m"),
    ],
)
def test_bad_processing_parameters_are_named_errors(kwargs, error, words):
    with pytest.raises(error, match=words):
        process(known_raw(), **kwargs)


def test_process_needs_a_raw_demo():
    with pytest.raises(InputError, match="RawDemo"):
        process("demo.csv")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- raw arrays


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda f: f["p_giver"].__setitem__((5, 0), np.nan), "p_giver is NaN or inf at sample 5"),
        (lambda f: f["t_s"].__setitem__(9, f["t_s"][8]), "times must increase"),
        (lambda f: f["q_giver"].__setitem__(3, [0.5, 0, 0, 0]), "not a unit quaternion"),
        (lambda f: f["alpha_g"].__setitem__(4, 1.2), "alpha_g is 1.2"),
        (lambda f: f.__setitem__("grip_giver_N", f["grip_giver_N"][:-1]), "shape"),
    ],
)
def test_raw_demo_rejects_bad_samples(change, words):
    fields = {k: (None if v is None else np.array(v)) for k, v in _fields(known_raw()).items()}
    change(fields)
    with pytest.raises(InputError, match=words):
        RawDemo(**fields)


# --------------------------------------------------------------------------- CSV


def test_csv_round_trip_then_process(tmp_path):
    raw = known_raw()
    path = write_csv(raw, tmp_path / "demo.csv")
    back = load_csv(path)
    for name, value in _fields(raw).items():
        np.testing.assert_allclose(getattr(back, name), value, atol=1e-10, err_msg=name)
    assert back.source == "demo.csv"
    a, b = process(raw), process(back)
    assert a.t_ho_s == b.t_ho_s
    np.testing.assert_allclose(b.p_giver, a.p_giver, atol=1e-9)
    np.testing.assert_allclose(b.w_receiver, a.w_receiver, atol=1e-6)


def test_csv_without_internal_wrench_is_flagged(tmp_path):
    path = write_csv(known_raw(u_int=False), tmp_path / "demo.csv")
    demo = process(load_csv(path))
    assert not demo.u_int_known and not demo.u_int.any()


def test_csv_with_hand_wrenches_gives_load_share_and_internal_wrench(tmp_path):
    """Form B: a still object, alpha_g shared by the hands, a squeeze along x between them."""
    raw = known_raw()
    m, g = 0.56, 9.81
    a = raw.alpha_g
    squeeze = 2.0 * np.sin(raw.t_s)  # N along x, equal and opposite
    zeros = np.zeros_like(a)
    u_g = np.column_stack((squeeze, zeros, a * m * g, zeros, zeros, zeros))
    u_r = np.column_stack((-squeeze, zeros, (1.0 - a) * m * g, zeros, zeros, zeros))
    header = [*demos.CSV_REQUIRED, *demos.CSV_LOAD_FORM_B]
    data = np.column_stack(
        (raw.t_s, raw.p_giver, raw.q_giver, raw.p_receiver, raw.q_receiver,
         raw.grip_giver_N, raw.grip_receiver_N, u_g, u_r)
    )  # fmt: skip
    path = tmp_path / "wrenches.csv"
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.12g")
    with pytest.raises(ConfigError, match="mass_kg"):
        load_csv(path)
    back = load_csv(path, mass_kg=m)
    np.testing.assert_allclose(back.alpha_g, a, atol=1e-6)
    assert back.u_int is not None
    np.testing.assert_allclose(back.u_int[:, 0], squeeze, atol=1e-6)
    np.testing.assert_allclose(back.u_int[:, 1:], 0.0, atol=1e-6)


def _csv_text(raw: RawDemo) -> list[str]:
    import io

    buf = io.StringIO()
    header = [*demos.CSV_REQUIRED, "alpha_g"]
    data = np.column_stack(
        (raw.t_s, raw.p_giver, raw.q_giver, raw.p_receiver, raw.q_receiver,
         raw.grip_giver_N, raw.grip_receiver_N, raw.alpha_g)
    )  # fmt: skip
    np.savetxt(buf, data[:50], delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    return buf.getvalue().splitlines()


def _set_cell(lines: list[str], line: int, column: str, text: str) -> list[str]:
    header = lines[0].split(",")
    cells = lines[line - 1].split(",")
    cells[header.index(column)] = text
    return [*lines[: line - 1], ",".join(cells), *lines[line:]]


def _quat_line(lines: list[str], line: int) -> list[str]:
    for c, v in (("receiver_qw", "0.5"), ("receiver_qx", "0"), ("receiver_qy", "0")):
        lines = _set_cell(lines, line, c, v)
    return _set_cell(lines, line, "receiver_qz", "0")


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (
            lambda ls: [ls[0].replace("giver_qz,", "", 1), *ls[1:]],
            r"missing columns \['giver_qz'\]",
        ),
        (
            lambda ls: [ls[0].replace("alpha_g", "alpha"), *ls[1:]],
            r"unexpected columns \['alpha'\]",
        ),
        (lambda ls: [ls[0] + ",giver_fx", *[x + ",0" for x in ls[1:]]], "not both"),
        (lambda ls: _set_cell(ls, 7, "giver_y", "nan"), "giver_x..giver_z is NaN or inf at line 7"),
        (lambda ls: _set_cell(ls, 8, "alpha_g", ""), "alpha_g is NaN or inf at line 8"),
        (lambda ls: _set_cell(ls, 9, "grip_giver_N", "12,5"), "line 9 has"),
        (lambda ls: _set_cell(ls, 10, "giver_z", "1.2m"), "line 10, column 'giver_z'"),
        (lambda ls: _quat_line(ls, 11), "not a unit quaternion at line 11"),
        (lambda ls: _set_cell(ls, 12, "t_s", "0.0"), "times must increase, but line 12"),
        (lambda ls: ls[:1], "no samples"),
        (lambda ls: ["# only a comment"], "empty"),
        (lambda ls: ["# a lab's note", *ls[:3], "", "# another", *ls[3:]], None),
    ],
)
def test_csv_errors_name_the_column_or_line(tmp_path, edit, words):
    path = tmp_path / "lab.csv"
    path.write_text("\n".join(edit(_csv_text(known_raw()))) + "\n")
    if words is None:  # comments and blank lines are fine
        assert load_csv(path).n == 50
        return
    with pytest.raises(FileFormatError, match=words):
        load_csv(path)


def test_a_missing_csv_is_a_missing_file(tmp_path):
    with pytest.raises(MissingFileError, match="no such file"):
        load_csv(tmp_path / "absent.csv")


# --------------------------------------------------------------------------- project MCAP trials


def hand_built_trial(seed: int = 0, t_go: float = 0.25, n: int = 1201) -> Trial:
    """A trial as the world records it (1 kHz, the demo topics), without the simulator."""
    t = np.arange(n) * 1e-3
    raw = known_raw(t)
    tr = Trial(meta={"t_go_s": t_go, "seed": seed, "scenario": "h2h", "object": "handle"})
    tr.set_series("/giver/ee/pose", t, np.column_stack((raw.p_giver, raw.q_giver)))
    tr.set_series("/receiver/ee/pose", t, np.column_stack((raw.p_receiver, raw.q_receiver)))
    tr.set_series("/giver/grip/force", t, raw.grip_giver_N)
    tr.set_series("/receiver/grip/force", t, raw.grip_receiver_N)
    tr.set_series(TOPIC_ALPHA_G, t, raw.alpha_g)
    assert raw.u_int is not None
    tr.set_series(TOPIC_U_INT, t, raw.u_int)
    return tr


def test_demo_from_trial_starts_at_go_and_keeps_every_sample_after(tmp_path):
    tr = hand_built_trial(t_go=0.25)
    raw = demo_from_trial(tr, source="x")
    assert raw.t_s[0] == pytest.approx(0.0) and raw.n == 1201 - 250
    np.testing.assert_allclose(raw.p_giver, tr.values("/giver/ee/pose")[250:, :3])
    path = write_trial(tr, tmp_path / "t.mcap")
    back = load_demo(path)
    np.testing.assert_allclose(back.alpha_g, raw.alpha_g)
    assert back.u_int is not None and raw.u_int is not None
    np.testing.assert_allclose(back.u_int, raw.u_int)
    assert back.source == "t.mcap"


def test_demo_from_trial_errors(tmp_path):
    tr = hand_built_trial()
    tr.remove("/receiver/grip/force")
    with pytest.raises(FileFormatError, match="/receiver/grip/force"):
        demo_from_trial(tr)
    tr = hand_built_trial()
    tr.remove(TOPIC_ALPHA_G)
    with pytest.raises(FileFormatError, match="neither"):
        demo_from_trial(tr)  # no load share and no ground truth to compute it
    tr = hand_built_trial()
    alpha = tr.values(TOPIC_ALPHA_G)[:, 0].copy()
    alpha[900:] = np.nan  # nobody supports the object: a drop
    tr.set_series(TOPIC_ALPHA_G, tr.series(TOPIC_ALPHA_G).t, alpha)
    with pytest.raises(InputError, match="alpha_g is NaN"):
        demo_from_trial(tr)


def test_a_few_undefined_load_share_ticks_are_filled_a_longer_gap_is_an_error():
    """Contact chatter can leave a tick or two where nobody pushes the object up."""
    tr = hand_built_trial(t_go=0.25)
    t = tr.series(TOPIC_ALPHA_G).t
    alpha = tr.values(TOPIC_ALPHA_G)[:, 0].copy()
    u_int = tr.values(TOPIC_U_INT).copy()
    short = slice(700, 703)  # 3 ticks
    alpha[short], u_int[short] = np.nan, np.nan
    tr.set_series(TOPIC_ALPHA_G, t, alpha)
    tr.set_series(TOPIC_U_INT, t, u_int)
    raw = demo_from_trial(tr)
    assert raw.meta["filled_load_share_samples"] == 3
    np.testing.assert_allclose(raw.alpha_g[450:453], 1.0)
    assert raw.u_int is not None
    np.testing.assert_allclose(raw.u_int[450:453, 0], 0.5 * t[700:703], atol=1e-12)  # linear
    alpha[700:720] = np.nan  # 20 ms: not a contact transient
    tr.set_series(TOPIC_ALPHA_G, t, alpha)
    with pytest.raises(InputError, match="alpha_g is NaN or inf at sample 450"):
        demo_from_trial(tr)


def test_load_demo_errors(tmp_path):
    with pytest.raises(MissingFileError):
        load_demo(tmp_path / "absent.mcap")
    (tmp_path / "not.mcap").write_text("t_s,giver_x\n")
    with pytest.raises(FileFormatError, match="not an MCAP file"):
        load_demo(tmp_path / "not.mcap")
    tr = hand_built_trial()
    tr.remove("/giver/ee/pose")
    with pytest.raises(FileFormatError, match="/giver/ee/pose"):
        load_demo(write_trial(tr, tmp_path / "no_pose.mcap"))


# --------------------------------------------------------------------------- recording (fakes)


def fake_runner(spec: DemoTrialSpec) -> dict:
    """Writes a hand-built trial; trial 1 is a drop."""
    tr = hand_built_trial(seed=spec.seed, n=700)
    tr.meta["demo"] = spec.meta()
    write_trial(tr, spec.path, tf_rate_hz=None)
    ok = spec.index != 1
    return {"success": ok, "failure": None if ok else "drop", "seed": spec.seed,
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}  # fmt: skip


def failing_on_index_2(spec: DemoTrialSpec) -> dict:
    if spec.index == 2:
        raise ValueError("the partner fell over")
    return fake_runner(spec)


def interrupted_on_index_3(spec: DemoTrialSpec) -> dict:
    if spec.index == 3:
        raise KeyboardInterrupt  # as Ctrl-C inside a trial
    return fake_runner(spec)


def _config(tmp_path: Path, **kw) -> DemoConfig:
    kw.setdefault("workers", 1)
    return DemoConfig(out_dir=tmp_path / "d", **kw)


def test_index_lists_every_trial_and_load_demos_takes_the_successful_ones(tmp_path):
    result = record_demos(_config(tmp_path, trials=3), progress=False, runner=fake_runner)
    doc = load_index(tmp_path / "d")
    assert doc == json.loads((tmp_path / "d" / INDEX_FILE).read_text())
    assert doc["complete"] and result.ran == 3 and result.resumed == 0
    assert [r["file"] for r in doc["trials"]] == ["demo-000.mcap", "demo-001.mcap", "demo-002.mcap"]
    assert [r["success"] for r in doc["trials"]] == [True, False, True]
    assert doc["trials"][1]["failure"] == "drop"
    assert {r["direction"] for r in doc["trials"]} == {DIRECTION_PLUS_X}
    assert {r["hold"] for r in doc["trials"]} == {HOLD_VERTICAL}
    from handoverkit.bench import trial_seed

    assert [r["seed"] for r in doc["trials"]] == [trial_seed(0, i) for i in range(3)]
    assert doc["summary"]["successes"] == 2 and doc["summary"]["failures"]["drop"] == 1
    loaded = load_demos(tmp_path / "d")
    assert [d.source for d in loaded] == ["demo-000.mcap", "demo-002.mcap"]
    assert loaded[1].meta["seed"] == trial_seed(0, 2) and loaded[1].meta["index"] == 2
    assert all(isinstance(process(d), ProcessedDemo) for d in loaded)


def test_resume_skips_finished_trials_records_the_rest_and_retries_errors(tmp_path):
    first = record_demos(_config(tmp_path, trials=4), progress=False, runner=failing_on_index_2)
    assert first.index["trials"][2]["status"] == "error"
    assert "fell over" in first.index["trials"][2]["error"]
    stamp = (tmp_path / "d" / "demo-000.mcap").stat().st_mtime_ns
    (tmp_path / "d" / "demo-003.mcap").unlink()  # a file gone: recorded again
    again = record_demos(_config(tmp_path, trials=5), progress=False, runner=fake_runner)
    assert (again.resumed, again.ran) == (2, 3)  # 0 and 1 kept; 2 (error), 3 (gone), 4 new
    assert again.index["complete"] and all(r["status"] == "ok" for r in again.index["trials"])
    assert (tmp_path / "d" / "demo-000.mcap").stat().st_mtime_ns == stamp


def test_interrupted_recording_leaves_complete_files_and_a_valid_index(tmp_path):
    cfg = _config(tmp_path, trials=6)
    with pytest.raises(KeyboardInterrupt):
        record_demos(cfg, progress=False, runner=interrupted_on_index_3)
    folder = tmp_path / "d"
    doc = load_index(folder)
    assert [r["index"] for r in doc["trials"]] == [0, 1, 2] and not doc["complete"]
    (folder / ".demo-003.mcap.abc123.tmp").write_bytes(b"half a file")  # a killed write
    assert record_demos(cfg, progress=False, runner=fake_runner).ran == 3
    assert sorted(p.name for p in folder.iterdir()) == [
        *(f"demo-{i:03d}.mcap" for i in range(6)), INDEX_FILE,
    ]  # fmt: skip


def test_pool_records_in_workers_and_keeps_the_finished_trials_on_an_interrupt(tmp_path):
    cfg = _config(tmp_path, trials=6, workers=2)
    with pytest.raises(KeyboardInterrupt):
        record_demos(cfg, progress=False, runner=interrupted_on_index_3)
    doc = load_index(tmp_path / "d")
    done = {r["index"] for r in doc["trials"]}
    assert 3 not in done and {0, 1, 2} <= done
    assert {r["metrics"]["openblas_threads"] for r in doc["trials"]} == {"1"}
    assert all((tmp_path / "d" / r["file"]).is_file() for r in doc["trials"])
    assert record_demos(cfg, progress=False, runner=fake_runner).index["complete"]


def test_another_configuration_is_an_error_not_mixed(tmp_path):
    record_demos(_config(tmp_path, trials=1), progress=False, runner=fake_runner)
    with pytest.raises(ConfigError, match="different recording: seed 0"):
        record_demos(_config(tmp_path, trials=1, seed=1), progress=False, runner=fake_runner)
    with pytest.raises(ConfigError, match="config_hash"):
        record_demos(
            _config(tmp_path, trials=1, object="bottle"), progress=False, runner=fake_runner
        )


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"pairing": "r2h"}, "pairing"),
        ({"trials": 0}, "trials"),
        ({"seed": -1}, "seed"),
        ({"workers": 0}, "workers"),
        ({"overrides": {"seed": 3}}, "per trial"),
    ],
)
def test_bad_recording_config_is_a_named_error(tmp_path, kwargs, words):
    with pytest.raises(ConfigError, match=words):
        _config(tmp_path, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [({"object": "anvil"}, "unknown 'anvil'"), ({"human_profile": "sleepy"}, "unknown 'sleepy'")],
)
def test_unknown_names_fail_before_any_trial(tmp_path, kwargs, words):
    with pytest.raises(ConfigError, match=words):
        record_demos(_config(tmp_path, **kwargs), progress=False, runner=fake_runner)
    assert not (tmp_path / "d" / INDEX_FILE).exists()


def test_index_errors(tmp_path):
    with pytest.raises(MissingFileError, match="handoverkit demos"):
        load_demos(tmp_path)
    (tmp_path / INDEX_FILE).write_text("{")
    with pytest.raises(FileFormatError, match="not valid JSON"):
        load_index(tmp_path)
    (tmp_path / INDEX_FILE).write_text(json.dumps({"format": "handoverkit.bench/1"}))
    with pytest.raises(FileFormatError, match="expected format"):
        load_index(tmp_path / INDEX_FILE)
    bad = {"format": demos.DEMOS_FORMAT, "trials": [{"index": 0}]}
    (tmp_path / INDEX_FILE).write_text(json.dumps(bad))
    with pytest.raises(FileFormatError, match="malformed"):
        load_index(tmp_path)
    gone = {
        "format": demos.DEMOS_FORMAT,
        "trials": [{"index": 0, "file": "x.mcap", "success": True}],
    }
    (tmp_path / INDEX_FILE).write_text(json.dumps(gone))
    with pytest.raises(MissingFileError, match=r"listed in demos\.json"):
        load_demos(tmp_path)


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["demos", "--trials", "0", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "trials" in err


# --------------------------------------------------------------------------- real recording


@pytest.mark.slow
def test_real_h2h_recording_through_the_cli_resumes_and_loads(tmp_path, capsys):
    """Two real h2h trials of the handle: files, index, resume, and demonstrations to learn from."""
    out = tmp_path / "demos"
    args = ["demos", "--pairing", "h2h", "--object", "handle", "--seed", "2", "--out", str(out)]
    assert main([*args, "--trials", "1", "--workers", "1", "--quiet"]) == 0
    stamp = (out / "demo-000.mcap").stat().st_mtime_ns
    assert main([*args, "--trials", "2", "--workers", "1", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "resumed 1 finished trials, ran 1" in printed
    assert (out / "demo-000.mcap").stat().st_mtime_ns == stamp  # not recorded again
    doc = load_index(out)
    assert doc["complete"] and [r["index"] for r in doc["trials"]] == [0, 1]
    assert sorted(p.name for p in out.iterdir()) == ["demo-000.mcap", "demo-001.mcap", INDEX_FILE]
    successes = [r for r in doc["trials"] if r["success"]]
    assert successes, doc["summary"]
    loaded = load_demos(out)
    assert len(loaded) == len(successes)
    for raw in loaded:
        assert raw.meta["object"] == "handle" and raw.meta["end_reason"] == "complete"
        assert raw.alpha_g[0] > 0.99 and raw.alpha_g[-1] < 0.01  # from the giver to the receiver
        assert raw.grip_giver_N.min() > -0.5 and raw.grip_receiver_N.min() > -0.5  # noise only
        assert raw.grip_giver_N[0] > 5.0  # the giver holds the 0.56 kg object at the start
        demo = process(raw)
        assert 0.0 < demo.t_ho_s < demo.t_s[-1]
        i = int(np.argmin(np.abs(demo.t_s - demo.t_ho_s)))
        assert np.linalg.norm(demo.p_giver[i]) < 1e-12
        assert 0.05 < demo.alpha_g[i] <= 1.0  # the hands are closest while both hold it
        assert demo.u_int_known and np.abs(demo.u_int[:, :3]).max() > 0.01
    # ... and learn from them: the model file reads back, with its figure beside it.
    from handoverkit.motion.cds import load_fluid_model

    model_path = tmp_path / "model.json"
    assert main(["learn", "fluid", "--demos", str(out), "--out", str(model_path), "--quiet"]) == 0
    assert f"learned from {len(loaded)} demonstrations" in capsys.readouterr().out
    load_fluid_model(model_path).giver_ds()
    assert model_path.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
