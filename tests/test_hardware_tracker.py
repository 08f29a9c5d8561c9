"""The partner's tracked hand on a real robot: the UDP pose datagram and its receiver."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from handoverkit.errors import ConfigError, InputError
from handoverkit.hardware.tracker import (
    POSE_DATAGRAM,
    POSE_MAGIC,
    PoseSender,
    UdpPoseSource,
    decode_pose,
    encode_pose,
    parse_tracker_url,
)

Q = np.array([math.cos(0.3), 0.0, math.sin(0.3), 0.0])


def _drain(source, t, tries=200):
    """Call the source until something arrives (loopback UDP is fast, not instant)."""
    for _ in range(tries):
        pose = source(t)
        if pose is not None:
            return pose
        time.sleep(0.001)
    return None


def test_the_datagram_round_trips_and_is_76_bytes():
    data = encode_pose(7, 12.5, [0.1, -0.2, 0.9], Q)
    assert len(data) == POSE_DATAGRAM.size == 76 and data[:4] == POSE_MAGIC
    seq, stamp, p, q = decode_pose(data)
    assert (seq, stamp) == (7, 12.5)
    np.testing.assert_allclose(p, [0.1, -0.2, 0.9])
    np.testing.assert_allclose(q, Q)


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d[:-1], "76-byte"),
        (lambda d: b"XXXX" + d[4:], "magic"),
        (lambda d: encode_pose(1, 0.0, [0, 0, 0], [2.0, 0, 0, 0]), "unit"),
        (lambda d: encode_pose(1, 0.0, [math.nan, 0, 0], [1.0, 0, 0, 0]), "non-finite"),
    ],
)
def test_malformed_datagrams_are_refused(mutate, match):
    with pytest.raises(InputError, match=match):
        decode_pose(mutate(encode_pose(1, 0.0, [0, 0, 0], Q)))


def test_the_source_keeps_the_newest_counts_losses_and_drops_bad_ones():
    now = [100.0]
    with UdpPoseSource("127.0.0.1", 0, latency_s=0.01, clock=lambda: now[0]) as src:
        assert src(0.0) is None and src.is_stale()
        with PoseSender("127.0.0.1", src.port) as tx:
            tx.send([0.5, 0.0, 1.0], Q)
            first = _drain(src, 1.0)
            assert first is not None and first.stamp_s == pytest.approx(0.99)
            np.testing.assert_allclose(first.p_world, [0.5, 0.0, 1.0])
            assert src(1.001) is first  # nothing new: the same object
            tx.seq += 2  # two poses lost on the way
            tx.send([0.6, 0.0, 1.0], Q)
            tx.send_raw(b"garbage")
            tx.send([0.7, 0.0, 1.0], Q)
            time.sleep(0.02)
            newest = src(2.0)
        assert newest is not first and newest.p_world[0] == pytest.approx(0.7)
        assert (src.received, src.lost_samples, src.bad_samples) == (3, 2, 1)
        assert not src.is_stale()
        now[0] += 1.0
        assert src.is_stale()


def test_bad_settings_and_urls():
    assert parse_tracker_url("udp://0.0.0.0:9870") == ("0.0.0.0", 9870)
    for bad in ("tcp://h:1", "udp://h", "udp://:5", "udp://h:0", "udp://h:x"):
        with pytest.raises(ConfigError):
            parse_tracker_url(bad)
    with pytest.raises(ConfigError):
        UdpPoseSource(latency_s=-1.0)
    with pytest.raises(ConfigError):
        UdpPoseSource(port=70000)
