"""The per-tick recorder keeps every declared column, sparse topics only where written."""

import math

import numpy as np
import pytest

from handoverkit.errors import InputError
from handoverkit.sim.recorder import TickRecorder


def _three_ticks() -> TickRecorder:
    rec = TickRecorder(10)
    rec.declare("/a", 2)
    rec.declare("/s", 3, sparse=True)
    rec.declare("/b", 1)
    assert rec.width == 2 + 1 + 3 + 1  # the sparse topic's presence column included
    for i in range(3):
        row = rec.begin_tick(0.001 * i)
        present = i != 1
        sparse = [1.0, i, 2.0 * i, 3.0 * i] if present else [0.0, *[math.nan] * 3]
        row[:] = [float(i), -float(i), *sparse, 10.0 + i]
        rec.add_scalars("/r/signal/", 0.001 * i, {"alpha": 0.5 * i, "n": float(i)})
    rec.add_text("/r/phase", 0.0, "wait")
    rec.add_text("/r/phase", 0.001, "wait")
    rec.add_text("/r/phase", 0.002, "open")
    return rec


def test_every_tick_topics_keep_all_rows_in_declared_order() -> None:
    trial = _three_ticks().to_trial({"seed": 1})
    a = trial.series("/a")
    np.testing.assert_array_equal(a.t, [0.0, 0.001, 0.002])
    np.testing.assert_array_equal(np.asarray(a.values), [[0, 0], [1, -1], [2, -2]])
    np.testing.assert_array_equal(trial.values("/b")[:, 0], [10, 11, 12])
    assert trial.meta["seed"] == 1


def test_sparse_topic_keeps_only_the_ticks_it_was_written() -> None:
    s = _three_ticks().to_trial({}).series("/s")
    np.testing.assert_array_equal(s.t, [0.0, 0.002])
    np.testing.assert_array_equal(np.asarray(s.values), [[0, 0, 0], [2, 4, 6]])


def test_a_written_nan_sample_of_a_sparse_topic_is_kept() -> None:
    """A sensor fault (a NaN sample that arrived) is data, not a missing tick."""
    rec = TickRecorder(2)
    rec.declare("/ft", 2, sparse=True)
    rec.begin_tick(0.0)[:] = [1.0, math.nan, math.nan]
    s = rec.to_trial({}).series("/ft")
    assert s.t.shape == (1,)
    assert np.isnan(np.asarray(s.values)).all()


def test_scalars_and_text_topics() -> None:
    trial = _three_ticks().to_trial({})
    np.testing.assert_array_equal(trial.values("/r/signal/alpha")[:, 0], [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(trial.series("/r/signal/n").t, [0.0, 0.001, 0.002])
    phase = trial.series("/r/phase")
    assert list(phase.values) == ["wait", "open"]  # repeats are dropped
    np.testing.assert_array_equal(phase.t, [0.0, 0.002])


def test_declaring_after_the_first_tick_or_twice_is_an_error() -> None:
    rec = TickRecorder(2)
    rec.declare("/a", 1)
    with pytest.raises(InputError, match="declared twice"):
        rec.declare("/a", 1)
    rec.begin_tick(0.0)
    with pytest.raises(InputError, match="before the first tick"):
        rec.declare("/b", 1)


def test_more_ticks_than_capacity_is_an_error() -> None:
    rec = TickRecorder(1)
    rec.declare("/a", 1)
    rec.begin_tick(0.0)
    with pytest.raises(InputError, match="n_max"):
        rec.begin_tick(0.001)
