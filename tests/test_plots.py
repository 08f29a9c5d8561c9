"""The timeline figure (seed 000 Fig. 10) and the haptic figure (seed 004 Fig. 8-9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from matplotlib.legend import Legend

from handoverkit.errors import ConfigError, InputError, MissingFileError
from handoverkit.metrics import compute_metrics
from handoverkit.plots import (
    FSM_GID,
    FSM_TRANSITION_GID,
    PASSING_GID,
    haptic_figure,
    phase_spans,
    plot_haptic,
    plot_load_share_estimate,
    plot_timeline,
    timeline_figure,
)
from handoverkit.trial import Trial

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
G = 9.81
MASS = 0.5


def small_handover(dt: float = 2e-3) -> Trial:
    """alpha_g ramps 1 -> 0 over [1.0, 1.5] s with a 5 N squeeze; both parties move and grip."""
    t = np.arange(0.0, 2.0, dt)
    n = t.size
    a = np.clip(1.0 - (t - 1.0) / 0.5, 0.0, 1.0)
    squeeze = np.where((t >= 0.9) & (t < 1.6), 5.0, 0.0)
    u_g, u_r = np.zeros((n, 6)), np.zeros((n, 6))
    u_g[:, 0], u_r[:, 0] = squeeze, -squeeze
    u_g[:, 2], u_r[:, 2] = a * MASS * G, (1 - a) * MASS * G
    tr = Trial(
        meta={
            "robot_role": "giver",
            "object_mass_kg": MASS,
            "scenario": "r2h",
            "controller": "threshold",
            "object": "bottle",
            "seed": 0,
        }
    )
    tr.set_series("/truth/giver/wrench", t, u_g)
    tr.set_series("/truth/receiver/wrench", t, u_r)
    tr.set_series("/truth/giver/contact", t, (t < 1.6).astype(float))
    tr.set_series("/truth/receiver/contact", t, (t >= 0.9).astype(float))
    rng = np.random.default_rng(0)
    tr.set_series("/giver/signal/alpha_hat", t, a + 0.01 * rng.normal(size=n))
    for role, v in (("giver", 0.1), ("receiver", -0.2)):
        twist = np.zeros((n, 6))
        twist[:, 0] = v * np.sin(np.pi * t / 2.0)
        tr.set_series(f"/{role}/ee/twist", t, twist)
        tr.set_series(f"/{role}/grip/force_cmd", t, np.where(t < 1.4, 10.0, 0.0))
        tr.set_series(f"/{role}/grip/force", t, np.where(t < 1.45, 9.0, 0.0))
    return tr


def png_shape(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    img = imread(path)
    return img.shape[0], img.shape[1]


def test_timeline_png(tmp_path: Path) -> None:
    tr = small_handover()
    path = plot_timeline(tr, tmp_path / "timeline.png", compute_metrics(tr))
    assert path.stat().st_size > 20_000
    assert png_shape(path) == (1200, 1125)  # 7.5 x 8 in at 150 dpi
    assert [p.name for p in tmp_path.iterdir()] == ["timeline.png"]  # no temp file left


def test_dpi_scales_the_image(tmp_path: Path) -> None:
    tr = small_handover(dt=1e-2)
    h1, w1 = png_shape(plot_timeline(tr, tmp_path / "a.png", dpi=60))
    h2, w2 = png_shape(plot_timeline(tr, tmp_path / "b.png", dpi=120))
    assert (h2, w2) == (2 * h1, 2 * w1)


def test_missing_topics_do_not_crash(tmp_path: Path) -> None:
    t = np.arange(0.0, 1.0, 0.01)
    only_speed = Trial(meta={"robot_role": "receiver"})
    only_speed.set_series("/receiver/ee/twist", t, np.ones((t.size, 6)))
    for i, tr in enumerate((Trial(), only_speed)):
        path = plot_timeline(tr, tmp_path / f"p{i}.png", dpi=60)
        assert path.read_bytes()[:8] == PNG_MAGIC
    # Without the object's mass the ground truth cannot be split; the estimate still plots.
    tr = small_handover(dt=1e-2)
    tr.meta.pop("object_mass_kg")
    assert plot_timeline(tr, tmp_path / "p2.png", dpi=60).stat().st_size > 0


def test_shading_marks_the_passing_phase(tmp_path: Path) -> None:
    """The passing phase [1.025, 1.475] s is shaded grey; a trial without one has no grey."""
    tr = small_handover(dt=1e-2)
    without = Trial(meta={})
    without.set_series("/giver/ee/twist", tr.series("/giver/ee/twist").t, np.zeros((200, 6)))
    img = imread(plot_timeline(tr, tmp_path / "a.png", dpi=60))
    # Count mid-grey pixels (the shade over white is ~0.91): present with a passing phase...
    grey = np.all(np.abs(img[..., :3] - 0.91) < 0.03, axis=-1).sum()
    img0 = imread(plot_timeline(without, tmp_path / "b.png", dpi=60))
    grey0 = np.all(np.abs(img0[..., :3] - 0.91) < 0.03, axis=-1).sum()
    assert grey > 2000 > grey0


def _strips(ax) -> np.ndarray:
    """``[start, end)`` of every passing-phase strip drawn in ``ax``, sorted."""
    found = [c for c in ax.collections if c.get_gid() == PASSING_GID]
    assert len(found) <= 1
    if not found:
        return np.zeros((0, 2))
    xs = [p.vertices[:, 0] for p in found[0].get_paths()]
    return np.array(sorted((x.min(), x.max()) for x in xs))


def test_shading_is_exactly_the_counted_samples() -> None:
    """The grey strips are the samples compute_metrics counts, in every panel.

    alpha_g chatters across the top of the band before the final ramp, and the
    object dips in the receiver's hand after the giver let go; the strips must
    add up to passing_time_s, start at passing_start_s, end at passing_end_s,
    and leave the dip after the release unshaded.
    """
    dt = 1e-3
    tr = small_handover(dt=dt)
    t = tr.series("/truth/giver/wrench").t
    u_g = np.array(tr.series("/truth/giver/wrench").values)
    u_r = np.array(tr.series("/truth/receiver/wrench").values)
    chatter = (t >= 0.95) & (t < 0.99)
    a = np.where(chatter, np.where(np.arange(t.size) % 2 == 0, 0.5, 1.0), 1.0)
    u_g[chatter, 2], u_r[chatter, 2] = a[chatter] * MASS * G, (1 - a[chatter]) * MASS * G
    dip = (t >= 1.7) & (t < 1.8)  # the giver let go at 1.6 s
    accel = np.zeros((t.size, 6))
    accel[dip, 2] = -3.0
    u_r[dip, 2] = MASS * (G - 3.0)
    tr.set_series("/truth/giver/wrench", t, u_g)
    tr.set_series("/truth/receiver/wrench", t, u_r)
    tr.set_series("/truth/object/accel", t, accel)
    m = compute_metrics(tr)
    fig = timeline_figure(tr, m, dpi=60)
    for ax in fig.axes[:4]:
        strips = _strips(ax)
        assert np.sum(strips[:, 1] - strips[:, 0]) == pytest.approx(m["passing_time_s"], abs=1e-9)
        assert strips[0, 0] == pytest.approx(m["passing_start_s"], abs=1e-12)
        assert strips[-1, 1] == pytest.approx(m["passing_end_s"], abs=1e-12)
        assert len(strips) == 20 + 1  # the chatter's 20 single samples, then the ramp
        assert strips[-1, 1] <= m["giver_release_time_s"]
        assert not np.any((strips[:, 1] > 1.7) & (strips[:, 0] < 1.8))  # the dip: unshaded
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert labels.count("passing phase") == 1


def test_synthetic_figure_shades_the_samples_in_the_band(tmp_path: Path) -> None:
    t = np.arange(0.0, 2.0, 0.01)
    a = np.clip(1.0 - (t - 1.0) / 0.5, 0.0, 1.0)
    path = plot_load_share_estimate(t, a, a, 0 * t, 0 * t, tmp_path / "s.png", dpi=60)
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="dpi"):
        plot_timeline(Trial(), tmp_path / "x.png", dpi=5)
    with pytest.raises(MissingFileError):
        plot_timeline(Trial(), tmp_path / "nope" / "x.png")


# --------------------------------------------------------------------------- haptic figure

# The R2H state machine of seed 004 Fig. 5-bottom with one abort (Fig. 9): the
# phase topic is recorded on change, so these are the change times.
PHASES = (
    ("cue_wait", 0.0),
    ("init", 0.5),
    ("approach", 1.0),
    ("wait", 2.0),
    ("sharing", 3.0),
    ("wait", 3.6),
    ("sharing", 4.2),
    ("release", 4.8),
    ("retract", 5.2),
)
T_END = 6.0
CUE_SIGNALS = ("f_z_N", "f_pull_N", "sharing_level_N", "abort_level_N", "phi_z_N", "phi_p_N")


def haptic_r2h(dt: float = 2e-3) -> Trial:
    """A tactile robot giver with two fingertips, its grip topics, cue signals and phases.

    Every column of every fingertip differs (finger 2 is finger 1 scaled and
    offset), so a wrong column or finger layout shows in the plotted data.
    """
    t = np.linspace(0.0, T_END, round(T_END / dt) + 1)
    n = t.size
    weight = MASS * G
    sharing = ((t >= 3.0) & (t < 3.6)) | ((t >= 4.2) & (t < 4.8))
    f_z = np.where(t < 0.5, 0.0, -weight) + np.where(sharing, 0.6 * weight, 0.0)
    f_z[t >= 4.8] = 0.0
    w = np.zeros((n, 2, 6))
    for i, (scale, offset) in enumerate(((1.0, 0.0), (1.3, 0.2))):
        w[:, i, 0] = scale * (4.0 + np.sin(3.0 * t)) + offset  # f_n
        w[:, i, 1] = scale * 0.5 * weight * np.cos(2.0 * t) + offset  # f_t1
        w[:, i, 2] = scale * 0.2 * weight * np.sin(2.0 * t) - offset  # f_t2
        w[:, i, 3] = scale * 2e-3 * np.sin(5.0 * t) + 1e-4 * offset  # tau_n
        w[:, i, 4:] = scale * 1e-3
    w[t >= 4.8, :, :] = 0.0  # opened
    tr = Trial(
        meta={
            "robot_role": "giver",
            "scenario": "r2h",
            "controller": "haptic-fsm",
            "object": "bottle",
            "seed": 0,
            "human_profile": "abort",
            "end_reason": "handover",
        }
    )
    tr.set_series("/giver/finger/wrench", t, w.reshape(n, 12))
    cmd = np.where(t < 4.8, 4.0 + 0.5 * np.sin(3.0 * t), 0.0)
    tr.set_series("/giver/grip/force_cmd", t, cmd)
    t_hold = np.floor(t / 0.02) * 0.02  # the gripper takes a new command every 20 ms
    tr.set_series("/giver/grip/force_accepted", t, np.interp(t_hold, t, cmd))
    tr.set_series("/giver/grip/force", t, w[:, :, 0].mean(axis=1))
    ctrl = t >= 0.5  # the controller steps from 0.5 s; its levels are known from 1.0 s
    known = np.where(t[ctrl] >= 1.0, 1.0, np.nan)
    signals = {
        "f_n_ls_N": 3.0 * np.ones(ctrl.sum()),
        "f_z_N": f_z[ctrl],
        "f_pull_N": np.where(t[ctrl] >= 4.6, 1.5, 0.1),
        "sharing_level_N": -0.5 * weight * known,
        "abort_level_N": -0.98 * weight * known,
        "phi_z_N": 1.0 * np.ones(ctrl.sum()),
        "phi_p_N": 0.6 * np.ones(ctrl.sum()),
    }
    for name, v in signals.items():
        tr.set_series(f"/giver/signal/{name}", t[ctrl], v)
    tr.set_series("/giver/phase", [p[1] for p in PHASES], [p[0] for p in PHASES])
    return tr


def expected_state_spans() -> dict[str, list[tuple[float, float]]]:
    """Each state from its change to the next change, the last one to the end."""
    out: dict[str, list[tuple[float, float]]] = {}
    ends = [p[1] for p in PHASES[1:]] + [T_END]
    for (state, t0), t1 in zip(PHASES, ends, strict=True):
        out.setdefault(state, []).append((t0, t1))
    return out


def state_shading(ax) -> dict[str, list[tuple[float, float]]]:
    """State -> its shaded ``[start, end)`` spans in ``ax`` (the collections with FSM_GID)."""
    out: dict[str, list[tuple[float, float]]] = {}
    for c in ax.collections:
        if c.get_gid() == FSM_GID:
            assert c.get_label() not in out  # one collection per state
            xs = [p.vertices[:, 0] for p in c.get_paths()]
            out[c.get_label()] = sorted((float(x.min()), float(x.max())) for x in xs)
    return out


def line(ax, label: str):
    (found,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return found


def test_haptic_figure_shades_each_state_from_change_to_change() -> None:
    tr = haptic_r2h(dt=1e-2)
    fig = haptic_figure(tr, dpi=60)
    assert len(fig.axes) == 5
    expected = expected_state_spans()
    changes = sorted({t for _, t in PHASES})
    colors = {}
    for ax in fig.axes:
        assert state_shading(ax) == expected  # exact: the recorded change times
        for c in ax.collections:
            if c.get_gid() == FSM_GID:
                colors.setdefault(c.get_label(), []).append(tuple(c.get_facecolor()[0]))
        lines = [ln for ln in ax.get_lines() if ln.get_gid() == FSM_TRANSITION_GID]
        assert sorted(float(ln.get_xdata()[0]) for ln in lines) == changes
    assert all(len(set(c)) == 1 for c in colors.values())  # one colour per state everywhere
    assert len({c[0] for c in colors.values()}) == len(colors)  # and distinct states differ
    # The states' legend is on the first panel, in order of first appearance.
    first_seen = list(dict.fromkeys(p[0] for p in PHASES))

    def legend_texts(ax) -> list[list[str]]:
        legends = [a for a in ax.get_children() if isinstance(a, Legend)]
        return [[t.get_text() for t in leg.get_texts()] for leg in legends]

    assert first_seen in legend_texts(fig.axes[0])
    assert not any(first_seen in legend_texts(ax) for ax in fig.axes[1:])
    assert ["fingertip 1", "fingertip 2"] in legend_texts(fig.axes[0])
    assert fig.axes[-1].get_xlim() == (0.0, T_END)


def test_haptic_panels_show_the_recorded_columns() -> None:
    """f_n, hypot(f_t1, f_t2), tau_n (mN m) per fingertip; grip and cue topics as recorded."""
    tr = haptic_r2h(dt=1e-2)
    t, raw = tr.series("/giver/finger/wrench").t, tr.values("/giver/finger/wrench")
    fig = haptic_figure(tr, dpi=60)
    ax_n, ax_t, ax_tau, ax_g, ax_c = fig.axes
    for i in range(2):
        cols = raw[:, 6 * i : 6 * i + 6]
        label = f"fingertip {i + 1}"
        for ax, want in (
            (ax_n, cols[:, 0]),
            (ax_t, np.hypot(cols[:, 1], cols[:, 2])),
            (ax_tau, 1e3 * cols[:, 3]),
        ):
            ln = line(ax, label)
            np.testing.assert_array_equal(ln.get_xdata(), t)
            np.testing.assert_allclose(ln.get_ydata(), want, rtol=0, atol=1e-12)
    assert "[mN m]" in ax_tau.get_ylabel()
    assert line(ax_n, "fingertip 1").get_color() == line(ax_t, "fingertip 1").get_color()
    assert line(ax_n, "fingertip 1").get_color() != line(ax_n, "fingertip 2").get_color()
    for label, topic in (
        ("command", "/giver/grip/force_cmd"),
        ("accepted (50 Hz)", "/giver/grip/force_accepted"),
        ("sensed", "/giver/grip/force"),
        ("$f_{nLS}$ (static)", "/giver/signal/f_n_ls_N"),
    ):
        np.testing.assert_array_equal(line(ax_g, label).get_ydata(), tr.scalar(topic)[1])
    assert line(ax_g, "accepted (50 Hz)").get_drawstyle() == "steps-post"
    np.testing.assert_array_equal(
        line(ax_c, "$f_z^w$").get_ydata(), tr.scalar("/giver/signal/f_z_N")[1]
    )
    share = line(ax_c, r"$\nu_s f_{z,i}$ (sharing)")
    y = np.asarray(share.get_ydata())
    t_share = np.asarray(share.get_xdata())
    assert np.all(np.isnan(y[t_share < 1.0])) and np.allclose(y[t_share >= 1.0], -0.5 * MASS * G)
    for label in (r"$\nu_w f_{z,i}$ (abort)", r"$\phi_z$", r"$\phi_p$", "$f_{pull}$"):
        line(ax_c, label)
    title = fig.get_suptitle()
    for word in ("r2h", "haptic-fsm", "abort", "handover"):
        assert word in title


def test_haptic_without_cues_has_four_panels() -> None:
    tr = haptic_r2h(dt=1e-2)
    for name in CUE_SIGNALS:
        tr.remove(f"/giver/signal/{name}")
    fig = haptic_figure(tr, dpi=60)
    assert len(fig.axes) == 4
    assert all(state_shading(ax) == expected_state_spans() for ax in fig.axes)
    line(fig.axes[3], "$f_{nLS}$ (static)")  # not a cue: still in the grasp-force panel
    # Only one cue recorded (and a level never known): the panel comes back, with that line alone.
    tr.set_series("/giver/signal/f_pull_N", [1.0, 2.0], [0.0, 1.0])
    tr.set_series("/giver/signal/sharing_level_N", [1.0, 2.0], [np.nan, np.nan])
    fig = haptic_figure(tr, dpi=60)
    assert len(fig.axes) == 5
    labels = [str(ln.get_label()) for ln in fig.axes[4].get_lines()]
    assert [x for x in labels if not x.startswith("_")] == ["$f_{pull}$"]


def test_phase_spans_merge_repeats_and_skip_no_state() -> None:
    tr = Trial()
    tr.set_series("/receiver/finger/wrench", [0.0, 2.0], np.ones((2, 6)))
    tr.set_series("/receiver/phase", [0.0, 0.2, 0.5, 1.0], ["approach", "approach", "-", "grasp"])
    assert phase_spans(tr, "receiver") == [("approach", 0.0, 0.5), ("grasp", 1.0, 2.0)]
    assert phase_spans(tr, "giver") == []
    tr.set_series("/receiver/phase", [0.0], [1.0])
    with pytest.raises(InputError, match="text topic"):
        phase_spans(tr, "receiver")


def test_haptic_picks_the_robot_with_tactile_data() -> None:
    """h2r: the receiver is the robot, from meta['parties'] or the older meta['robot_role']."""
    t = np.linspace(0.0, 1.0, 11)
    for meta in (
        {"parties": {"giver": {"kind": "human"}, "receiver": {"kind": "robot"}}},
        {"robot_role": "receiver"},
    ):
        tr = Trial(meta=meta)
        tr.set_series("/receiver/finger/wrench", t, np.ones((11, 6)))
        tr.set_series("/receiver/phase", [0.0, 0.4], ["approach", "grasp"])
        fig = haptic_figure(tr, dpi=60)
        assert len(fig.axes) == 4
        assert len(line(fig.axes[0], "fingertip 1").get_ydata()) == 11
        assert state_shading(fig.axes[0]) == {"approach": [(0.0, 0.4)], "grasp": [(0.4, 1.0)]}


def test_haptic_without_tactile_data_says_so(tmp_path: Path) -> None:
    tr = haptic_r2h(dt=1e-2)
    tr.remove("/giver/finger/wrench")
    with pytest.raises(InputError, match="no robot with tactile data"):
        haptic_figure(tr)
    with pytest.raises(InputError, match="no robot with tactile data"):
        plot_haptic(Trial(), tmp_path / "x.png")
    with pytest.raises(InputError, match="'/receiver/finger/wrench' is missing"):
        haptic_figure(haptic_r2h(dt=1e-2), role="receiver")
    with pytest.raises(ConfigError, match="role"):
        haptic_figure(haptic_r2h(dt=1e-2), role="robot")
    bad = Trial(meta={"robot_role": "giver"})
    bad.set_series("/giver/finger/wrench", [0.0, 1.0], np.ones((2, 7)))
    with pytest.raises(InputError, match="6 n_fingers columns"):
        haptic_figure(bad)
    with pytest.raises(ConfigError, match="dpi"):
        haptic_figure(haptic_r2h(dt=1e-2), dpi=10)
    assert list(tmp_path.iterdir()) == []


def test_plot_haptic_writes_a_png_atomically(tmp_path: Path, monkeypatch) -> None:
    tr = haptic_r2h(dt=1e-2)
    path = plot_haptic(tr, tmp_path / "haptic.png", dpi=60)
    assert png_shape(path) == (round(60 * (1.75 * 5 + 1.0)), 480)  # 8 x 9.75 in at 60 dpi
    assert [p.name for p in tmp_path.iterdir()] == ["haptic.png"]
    good = path.read_bytes()

    def broken(self, fh, **kwargs) -> None:
        fh.write(PNG_MAGIC)  # a partial file...
        raise RuntimeError("disk full")  # ...then the writer fails

    monkeypatch.setattr("matplotlib.figure.Figure.savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        plot_haptic(tr, tmp_path / "haptic.png", dpi=60)
    with pytest.raises(RuntimeError, match="disk full"):
        plot_haptic(tr, tmp_path / "new.png", dpi=60)
    assert [p.name for p in tmp_path.iterdir()] == ["haptic.png"]  # no partial or temp file
    assert path.read_bytes() == good  # the old figure is left as it was


def test_visual_servo_figure_draws_the_error_and_both_velocity_parts(tmp_path):
    from handoverkit.plots import plot_visual_servo, visual_servo_figure

    t = np.arange(0.0, 6.0, 1.0 / 60.0)
    tr = Trial(meta={"robot_role": "receiver", "scenario": "h2r", "controller": "haptic-fsm"})
    on = t >= 1.0
    err = np.where(on, 0.05 * np.exp(-0.8 * (t - 1.0)), np.nan)
    tr.set_series("/receiver/signal/vs_error_m", t, err)
    for name, v in (("vs_v_cl_mps", 0.04), ("vs_v_d_mps", 0.06), ("vs_w_cl_radps", 0.1),
                    ("vs_w_d_radps", 0.2)):  # fmt: skip
        tr.set_series(f"/receiver/signal/{name}", t, np.where(on, v, np.nan))
    tr.set_series("/receiver/phase", [0.0, 1.0, 5.0], ["cue_wait", "approach", "grasp"])
    fig = visual_servo_figure(tr, eps_vs_m=0.0075)
    ax_e, ax_v, ax_w = fig.axes[:3]
    lines = {ln.get_label(): ln for ln in ax_e.get_lines()}
    np.testing.assert_allclose(lines["$|e|$"].get_ydata(), 1e3 * err)
    assert lines["$\\epsilon_{vs}$"].get_ydata()[0] == pytest.approx(7.5)
    for ax, values in ((ax_v, (40.0, 60.0)), (ax_w, (100.0, 200.0))):
        parts = [ln for ln in ax.get_lines() if ln.get_label().startswith("$|")]
        assert len(parts) == 2  # closed loop and disturbance, besides the state lines
        got = sorted(1e3 * float(np.nanmax(ln.get_ydata())) for ln in parts)
        np.testing.assert_allclose(got, values)
    assert ax_e.get_xlim()[0] < 1.0 < ax_e.get_xlim()[1]
    out = plot_visual_servo(tr, tmp_path / "vs.png")
    assert out.stat().st_size > 10_000
    with pytest.raises(InputError, match="vision"):
        visual_servo_figure(Trial())
    with pytest.raises(ConfigError):
        visual_servo_figure(tr, role="robot")
