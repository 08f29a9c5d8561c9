"""The partner's tracked hand on a real robot: a UDP pose stream, and its loopback sender.

In the simulation the robot's tracker of its partner's hand (an OptiTrack on
the wrist in seed 000; seed 004's camera) is a simulated sensor. On a robot it
is whatever the lab has, forwarding poses over UDP to the control PC:
:class:`UdpPoseSource` receives them and hands
:func:`~handoverkit.hardware.franka.run_franka` the newest as a
:class:`~handoverkit.party.TrackedPose` (its ``partner_source``). Without one
a controller never sees its partner (it holds, calibrates and waits).

**The datagram** (little-endian, 76 bytes; :data:`POSE_DATAGRAM`): the magic
``b"HKTP"``, a version ``u16`` (:data:`POSE_VERSION`), flags ``u16`` (0),
a sequence number ``u32`` (one per pose; gaps count as lost), the sender's
stamp ``f64`` (s, its own clock: kept for the record, never compared with
the robot's), the position ``3 x f64`` (m) and the orientation ``4 x f64``
(``w, x, y, z``), both in the **robot's base frame** (``O``, where libfranka's
``O_T_EE`` lives: the sender applies the mocap-to-robot calibration).
:func:`encode_pose` and :func:`decode_pose` are the reference; a forwarder in
another language packs ``<4sHHId3d4d``.

**Time.** The robot does not share the sender's clock, so a pose is stamped
on arrival with the loop's time minus ``latency_s`` (the tracker's capture
and transfer delay, measured once by the lab; 10 ms is the simulated
tracker's), which is how the simulation stamps its tracker samples too.

A malformed datagram (wrong size, magic or version; a non-finite value; a
quaternion that is not unit within 1e-3) is dropped and counted in
:attr:`UdpPoseSource.bad_samples`, never delivered: the controller keeps the
last good pose, and :meth:`UdpPoseSource.is_stale` says when it has gone quiet.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from collections.abc import Callable

import numpy as np

from handoverkit.errors import ConfigError, InputError
from handoverkit.hardware import ClosesOnExit
from handoverkit.party import TrackedPose

__all__ = [
    "POSE_DATAGRAM",
    "POSE_MAGIC",
    "POSE_VERSION",
    "TRACKER_URL_SCHEME",
    "PoseSender",
    "UdpPoseSource",
    "decode_pose",
    "encode_pose",
    "parse_tracker_url",
]

POSE_MAGIC = b"HKTP"
POSE_VERSION = 1
POSE_DATAGRAM = struct.Struct("<4sHHId3d4d")
"""The pose datagram: magic, version, flags, sequence, stamp, p (3), q (4)."""

TRACKER_URL_SCHEME = "udp://"

_MAX_DRAIN = 1024  # datagrams read per call at most (a backlog is drained, newest kept)


def parse_tracker_url(url: str) -> tuple[str, int]:
    """``(host, port)`` of ``udp://HOST:PORT`` (the address to listen on; ``0.0.0.0`` for all).

    Raises:
        ConfigError: another scheme, no host, or no port 1-65535.
    """
    if not isinstance(url, str) or not url.startswith(TRACKER_URL_SCHEME):
        raise ConfigError(f"--tracker: expected udp://HOST:PORT, got {url!r}")
    host, _, port = url[len(TRACKER_URL_SCHEME) :].strip("/").partition(":")
    if not host or " " in host or "/" in host:
        raise ConfigError(f"--tracker: expected udp://HOST:PORT with a host, got {url!r}")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ConfigError(f"--tracker: expected a port 1-65535 in {url!r}, got {port!r}")
    return host, int(port)


def encode_pose(seq: int, stamp_s: float, p: object, q: object) -> bytes:
    """One pose datagram (module docstring).

    Raises:
        InputError: a position or orientation of the wrong size.
    """
    pa = np.asarray(p, dtype=float).reshape(-1)
    qa = np.asarray(q, dtype=float).reshape(-1)
    if pa.shape != (3,) or qa.shape != (4,):
        raise InputError(f"encode_pose: expected p (3,) and q (4,), got {pa.shape}, {qa.shape}")
    return POSE_DATAGRAM.pack(
        POSE_MAGIC, POSE_VERSION, 0, int(seq) & 0xFFFFFFFF, float(stamp_s), *pa, *qa
    )


def decode_pose(data: bytes) -> tuple[int, float, np.ndarray, np.ndarray]:
    """``(seq, stamp_s, p, q)`` of a datagram; ``q`` renormalised.

    Raises:
        InputError: wrong size, magic or version, non-finite values, or a
            quaternion that is not unit within 1e-3.
    """
    if len(data) != POSE_DATAGRAM.size:
        raise InputError(
            f"decode_pose: expected a {POSE_DATAGRAM.size}-byte datagram, got {len(data)} bytes"
        )
    magic, version, _flags, seq, stamp, *vals = POSE_DATAGRAM.unpack(data)
    if magic != POSE_MAGIC or version != POSE_VERSION:
        raise InputError(
            f"decode_pose: expected magic {POSE_MAGIC!r} version {POSE_VERSION}, "
            f"got {magic!r} version {version}"
        )
    v = np.array(vals, dtype=float)
    if not (math.isfinite(stamp) and np.all(np.isfinite(v))):
        raise InputError("decode_pose: non-finite stamp, position or orientation")
    q = v[3:]
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > 1e-3:
        raise InputError(f"decode_pose: the orientation is not a unit quaternion (norm {n:.4f})")
    return int(seq), float(stamp), v[:3].copy(), q / n


class UdpPoseSource(ClosesOnExit):
    """The partner's hand poses streamed over UDP (module docstring); a ``partner_source``.

    Binds a non-blocking UDP socket to ``host:port``. Calling the source with
    the loop's time ``t_s`` drains what has arrived (at most 1024 datagrams),
    keeps the newest good pose, and returns it as a
    :class:`~handoverkit.party.TrackedPose` stamped ``t_s - latency_s`` on the
    call it arrived; later calls return the same object until a newer pose
    arrives (a controller updates its predictor on a new stamp only). Never
    blocks: it can sit in the 1 kHz loop. Not thread-safe.

    Args:
        host: the address to listen on (``"0.0.0.0"``: every interface).
        port: the UDP port (0: any free one; see :attr:`port`).
        latency_s: the tracker's capture-to-arrival delay, s (>= 0).
        stale_after_s: :meth:`is_stale` after this long without a good pose, s.
        clock: the monotonic clock for staleness, s.

    Attributes:
        received: good poses received.
        lost_samples: sequence numbers skipped (poses lost on the way).
        bad_samples: datagrams dropped as malformed.

    Raises:
        ConfigError: bad settings.
        OSError: the port cannot be bound (in use).
    """

    def __init__(
        self,
        host: str = "0.0.0.0",
        port: int = 0,
        *,
        latency_s: float = 0.01,
        stale_after_s: float = 0.2,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        for name, v in (("latency_s", latency_s), ("stale_after_s", stale_after_s)):
            if isinstance(v, bool) or not (isinstance(v, int | float) and 0 <= v < math.inf):
                raise ConfigError(f"UdpPoseSource.{name}: expected a finite number >= 0, got {v!r}")
        if isinstance(port, bool) or not (isinstance(port, int) and 0 <= port <= 65535):
            raise ConfigError(f"UdpPoseSource.port: expected 0-65535, got {port!r}")
        self.latency_s = float(latency_s)
        self.stale_after_s = float(stale_after_s)
        self._clock = clock
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, port))
            sock.setblocking(False)
        except BaseException:
            sock.close()
            raise
        self._sock = sock
        self.port = int(sock.getsockname()[1])
        self.received = 0
        self.lost_samples = 0
        self.bad_samples = 0
        self._seq: int | None = None
        self._pose: TrackedPose | None = None
        self._t_good: float | None = None

    def __call__(self, t_s: float) -> TrackedPose | None:
        """The newest pose at loop time ``t_s`` (a new object only when a new pose arrived)."""
        newest: tuple[np.ndarray, np.ndarray] | None = None
        for _ in range(_MAX_DRAIN):
            try:
                data = self._sock.recv(256)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            try:
                seq, _, p, q = decode_pose(data)
            except InputError:
                self.bad_samples += 1
                continue
            if self._seq is not None:
                gap = (seq - self._seq - 1) & 0xFFFFFFFF
                if gap < 0x80000000:  # forward: poses skipped; backward: reordered, dropped
                    self.lost_samples += gap
                else:
                    continue
            self._seq = seq
            self.received += 1
            newest = (p, q)
        if newest is not None:
            self._pose = TrackedPose(float(t_s) - self.latency_s, newest[0], newest[1])
            self._t_good = self._clock()
        return self._pose

    def is_stale(self) -> bool:
        """No good pose for ``stale_after_s`` (or none yet)."""
        return self._t_good is None or self._clock() - self._t_good > self.stale_after_s

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self._sock.close()


class PoseSender(ClosesOnExit):
    """Sends pose datagrams to ``host:port`` (a forwarder's reference, and the tests' tracker)."""

    def __init__(self, host: str, port: int) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._to = (host, int(port))
        self.seq = 0

    def send(self, p: object, q: object, stamp_s: float | None = None) -> None:
        """Send one pose (the next sequence number; ``stamp_s`` default: now)."""
        self.seq += 1
        stamp = time.monotonic() if stamp_s is None else float(stamp_s)
        self._sock.sendto(encode_pose(self.seq, stamp, p, q), self._to)

    def send_raw(self, data: bytes) -> None:
        """Send arbitrary bytes (to test what a receiver does with them)."""
        self._sock.sendto(data, self._to)

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()
