"""The timeline figure (seed 000 Fig. 10): a real PNG, robust to missing topics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from handoverkit.errors import ConfigError, MissingFileError
from handoverkit.metrics import compute_metrics
from handoverkit.plots import PASSING_GID, plot_load_share_estimate, plot_timeline, timeline_figure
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
