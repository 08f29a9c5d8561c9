"""A wrist force/torque sensor on a real robot: the ATI Net F/T over RDT, and its loopback double.

A real robot's 1 kHz loop reads its wrist wrench from a :class:`WrenchSource`:
``read()`` never blocks and returns the newest sample received since the last
call, or ``None`` when nothing new came. :class:`NetFTSource` is the first
implementation, the ATI Net F/T interface box streaming Raw Data Transfer (RDT)
records over UDP. :class:`FakeNetFT` answers the same protocol on 127.0.0.1, for
the tests and for developing without a box.

The protocol, as the ATI Net F/T manual's RDT section and the public drivers
(ROS ``netft_rdt_driver`` and its descendants) describe it. It is written from
those sources and has not yet been checked against a real box:

* the box listens on UDP port 49152 (:data:`NETFT_PORT`) and answers to the
  address and port a request came from;
* a request is 8 bytes, big-endian ``>HHI``: the header ``0x1234``, a command
  (:class:`RdtCommand`) and a sample count (0: stream until stopped);
* a response record is 36 bytes, big-endian ``>IIIiiiiii``: ``rdt_sequence``
  (one per record, restarting with each streaming request), ``ft_sequence``
  (the box's internal sample number), ``status`` (0 when healthy), then
  ``Fx, Fy, Fz, Tx, Ty, Tz`` in counts. Buffered streaming packs several
  records into one datagram;
* ``force = counts / counts_per_force`` and ``torque = counts /
  counts_per_torque``. The box publishes both factors (``cfgcpf``,
  ``cfgcpt``) with their units (``scfgfu``, ``scfgtu``) at
  ``http://<box>/netftapi2.xml``; :func:`load_netft_calibration` reads a saved
  copy. Many drivers hard-code 1,000,000 counts per unit
  (:data:`ATI_TYPICAL_COUNTS_PER_UNIT`): a common setting, not a guarantee, so
  :class:`NetFTSource` takes both factors as required settings.

Bad samples follow the project's convention: a record whose status word is not
zero, or a datagram whose length is not a whole number of records, is
delivered with ``ok=False`` and a NaN wrench, so a consumer that checks
finiteness (:class:`~handoverkit.controllers.sensing.RobotSensing`) holds its
last good value.

Wrenches are ``[f; tau]`` 6-vectors in the sensor frame, N and N m, as the box
reports them (after the tool transform, if one is configured on the box).
"""

from __future__ import annotations

import contextlib
import math
import numbers
import select
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Any, NamedTuple, Protocol, runtime_checkable
from xml.etree import ElementTree

import numpy as np

from handoverkit.errors import (
    ConfigError,
    FileFormatError,
    InputError,
    MissingFileError,
    SensorError,
)
from handoverkit.hardware import ClosesOnExit

__all__ = [
    "ATI_TYPICAL_COUNTS_PER_UNIT",
    "NETFT_PORT",
    "NETFT_URL_SCHEME",
    "RDT_HEADER",
    "RDT_RECORD",
    "RDT_REQUEST",
    "STREAMING_COMMANDS",
    "FakeNetFT",
    "NetFTCalibration",
    "NetFTSource",
    "RdtCommand",
    "RdtRecord",
    "WrenchSample",
    "WrenchSource",
    "counts_from_wrench",
    "decode_rdt_records",
    "decode_rdt_request",
    "encode_rdt_records",
    "encode_rdt_request",
    "load_netft_calibration",
    "netft_calibration_from_xml",
    "parse_netft_url",
    "wrench_from_counts",
]

NETFT_PORT = 49152
"""The UDP port the Net F/T box listens on for RDT requests."""

NETFT_URL_SCHEME = "netft://"
"""How the command line names a box: ``netft://HOST`` or ``netft://HOST:PORT``."""


def parse_netft_url(url: str) -> tuple[str, int]:
    """``(host, port)`` of ``netft://HOST[:PORT]`` (the port defaults to :data:`NETFT_PORT`).

    Raises:
        ConfigError: another scheme, no host, or a port that is not 1-65535.
    """
    if not isinstance(url, str) or not url.startswith(NETFT_URL_SCHEME):
        raise ConfigError(f"--ft: expected netft://HOST[:PORT], got {url!r}")
    rest = url[len(NETFT_URL_SCHEME) :].strip("/")
    host, _, port_text = rest.partition(":")
    if not host or "/" in host or " " in host:
        raise ConfigError(f"--ft: expected netft://HOST[:PORT] with a host name, got {url!r}")
    if not port_text:
        return host, NETFT_PORT
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ConfigError(f"--ft: expected a port 1-65535 in {url!r}, got {port_text!r}")
    return host, int(port_text)


RDT_HEADER = 0x1234
"""The first field of every RDT request."""

ATI_TYPICAL_COUNTS_PER_UNIT = 1_000_000.0
"""The counts per N (and per N m) many drivers assume; check ``cfgcpf``/``cfgcpt`` on the box."""

RDT_REQUEST = struct.Struct(">HHI")
"""An RDT request: header, command, sample count (8 bytes, big-endian)."""

RDT_RECORD = struct.Struct(">IIIiiiiii")
"""An RDT record: rdt_sequence, ft_sequence, status, Fx..Tz in counts (36 bytes, big-endian)."""

_UINT32 = 1 << 32
_INT32_MIN, _INT32_MAX = -(1 << 31), (1 << 31) - 1
_MAX_DATAGRAM_BYTES = 65536
_MAX_RECORDS_PER_DATAGRAM = 65507 // RDT_RECORD.size  # the largest UDP payload over IPv4
_MAX_DATAGRAMS_PER_READ = 1024
"""A bound on one ``read()``: a flood cannot hold the 1 kHz loop (the rest waits a tick)."""


class RdtCommand(IntEnum):
    """The RDT request commands of the Net F/T."""

    STOP = 0x0000
    """End the stream."""
    START_REALTIME = 0x0002
    """High-speed real-time streaming: one record per datagram."""
    START_BUFFERED = 0x0003
    """Buffered streaming: several records per datagram."""
    START_MULTI_UNIT = 0x0004
    """Multi-unit streaming, as the manual lists it; its records are read like real-time ones."""
    RESET_THRESHOLD_LATCH = 0x0041
    """Clear the latched state of the box's threshold monitoring."""
    SET_SOFTWARE_BIAS = 0x0042
    """Tare: the box subtracts its current reading from every later record."""


STREAMING_COMMANDS: dict[str, RdtCommand] = {
    "realtime": RdtCommand.START_REALTIME,
    "buffered": RdtCommand.START_BUFFERED,
    "multi-unit": RdtCommand.START_MULTI_UNIT,
}
"""The streaming modes :class:`NetFTSource` can request, by name."""

_START_COMMANDS = frozenset(STREAMING_COMMANDS.values())


class RdtRecord(NamedTuple):
    """One decoded RDT record.

    Attributes:
        rdt_sequence: the record's number in this stream (uint32, wraps).
        ft_sequence: the box's internal sample number (uint32, wraps).
        status: the box's status word; 0 when healthy.
        counts: ``(Fx, Fy, Fz, Tx, Ty, Tz)`` in counts (int32 each).
    """

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]


@dataclass(frozen=True, eq=False, slots=True)
class WrenchSample:
    """One wrist wrench sample as the real-robot loop receives it.

    Attributes:
        t_s: host monotonic time the datagram was received, s
            (``time.monotonic()`` unless the source was given another clock);
            the records of one buffered datagram share it.
        wrench: (6,) read-only ``[f; tau]``, N and N m, sensor frame; NaN when
            ``ok`` is False.
        sequence: the record's ``rdt_sequence``; -1 for a malformed datagram.
        ok: False for a nonzero status word or a malformed datagram.
        status: the box's status word (0 when healthy or unknown).
    """

    t_s: float
    wrench: np.ndarray
    sequence: int
    ok: bool
    status: int = 0


@runtime_checkable
class WrenchSource(Protocol):
    """What a real robot's 1 kHz loop reads its wrist wrench from.

    ``read()`` must never block: it returns the newest sample received since
    the previous call, or ``None`` when nothing new came.
    """

    def read(self) -> WrenchSample | None:
        """The newest sample since the last call, or ``None``; never blocks."""
        ...

    def close(self) -> None:
        """Stop the stream and release the sensor."""
        ...


# ---------------------------------------------------------------------------
# The wire format: pure functions of bytes and arrays.
# ---------------------------------------------------------------------------


def encode_rdt_request(command: int, sample_count: int = 0) -> bytes:
    """An RDT request datagram (8 bytes, ``>HHI``).

    Args:
        command: an :class:`RdtCommand` (or any uint16).
        sample_count: records to stream, 0 for until stopped (uint32).

    Raises:
        InputError: a field out of its unsigned range.
    """
    _check_uint("RDT request command", command, 16)
    _check_uint("RDT request sample_count", sample_count, 32)
    return RDT_REQUEST.pack(RDT_HEADER, int(command), int(sample_count))


def decode_rdt_request(data: bytes) -> tuple[int, int]:
    """``(command, sample_count)`` of an RDT request datagram.

    Raises:
        InputError: not 8 bytes, or a header other than ``0x1234``.
    """
    if len(data) != RDT_REQUEST.size:
        raise InputError(f"RDT request: expected {RDT_REQUEST.size} bytes, got {len(data)}")
    header, command, sample_count = RDT_REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise InputError(f"RDT request: expected header 0x{RDT_HEADER:04x}, got 0x{header:04x}")
    return int(command), int(sample_count)


def encode_rdt_records(records: Iterable[RdtRecord]) -> bytes:
    """One datagram holding ``records`` back to back (36 bytes each).

    Raises:
        InputError: a field out of its range (sequence and status uint32,
            counts int32).
    """
    out = []
    for r in records:
        try:
            out.append(RDT_RECORD.pack(r.rdt_sequence, r.ft_sequence, r.status, *r.counts))
        except struct.error as exc:
            raise InputError(f"RDT record {r!r}: a field is out of range ({exc})") from exc
    return b"".join(out)


def decode_rdt_records(data: bytes | bytearray | memoryview) -> list[RdtRecord]:
    """The records of one RDT datagram, oldest first.

    Raises:
        InputError: the length is not a positive multiple of 36 bytes.
    """
    n = len(data)
    if n == 0 or n % RDT_RECORD.size:
        raise InputError(
            f"RDT datagram: expected a positive multiple of {RDT_RECORD.size} bytes, got {n}"
        )
    return [
        RdtRecord(u[0], u[1], u[2], (u[3], u[4], u[5], u[6], u[7], u[8]))
        for u in RDT_RECORD.iter_unpack(data)
    ]


def wrench_from_counts(
    counts: object, counts_per_force: float, counts_per_torque: float
) -> np.ndarray:
    """The wrench ``[f; tau]`` (N, N m) of raw counts: ``f = c_f / cpf``, ``tau = c_tau / cpt``.

    Args:
        counts: (..., 6) ``Fx, Fy, Fz, Tx, Ty, Tz`` in counts.
        counts_per_force: counts per N (the box's ``cfgcpf``).
        counts_per_torque: counts per N m (the box's ``cfgcpt``).

    Returns:
        (..., 6) float array.
    """
    c = np.asarray(counts, dtype=float)
    if c.ndim == 0 or c.shape[-1] != 6:
        raise InputError(f"wrench_from_counts: expected counts of shape (..., 6), got {c.shape}")
    out = np.empty_like(c)
    out[..., :3] = c[..., :3] / counts_per_force
    out[..., 3:] = c[..., 3:] / counts_per_torque
    return out


def counts_from_wrench(
    wrench: object, counts_per_force: float, counts_per_torque: float
) -> np.ndarray:
    """The raw counts the box would send for ``wrench`` (the inverse of :func:`wrench_from_counts`).

    Args:
        wrench: (..., 6) ``[f; tau]``, N and N m.
        counts_per_force: counts per N.
        counts_per_torque: counts per N m.

    Returns:
        (..., 6) int64 counts, rounded to the nearest count.

    Raises:
        InputError: a non-finite wrench, or counts beyond the int32 range of a record.
    """
    w = np.asarray(wrench, dtype=float)
    if w.ndim == 0 or w.shape[-1] != 6 or not np.all(np.isfinite(w)):
        raise InputError(
            f"counts_from_wrench: expected a finite wrench of shape (..., 6), got {wrench!r}"
        )
    c = np.empty_like(w)
    c[..., :3] = w[..., :3] * counts_per_force
    c[..., 3:] = w[..., 3:] * counts_per_torque
    c = np.rint(c)
    if np.any(c < _INT32_MIN) or np.any(c > _INT32_MAX):
        raise InputError(
            f"counts_from_wrench: {wrench!r} is beyond the int32 counts of an RDT record "
            f"at {counts_per_force} counts/N and {counts_per_torque} counts/(N m)"
        )
    return c.astype(np.int64)


# ---------------------------------------------------------------------------
# The box's calibration, from a saved netftapi2.xml.
# ---------------------------------------------------------------------------

_FORCE_UNITS = frozenset({"N"})
_TORQUE_UNITS = frozenset({"N-m", "Nm", "N m"})


@dataclass(frozen=True)
class NetFTCalibration:
    """The scaling a Net F/T box publishes in its ``netftapi2.xml``.

    Attributes:
        counts_per_force: counts per N (``cfgcpf``).
        counts_per_torque: counts per N m (``cfgcpt``).
        rdt_rate_hz: the box's RDT output rate (``comrdtrate``), Hz; None when
            the file does not give it.
    """

    counts_per_force: float  # counts/N
    counts_per_torque: float  # counts/(N m)
    rdt_rate_hz: float | None = None  # Hz

    def __post_init__(self) -> None:
        _positive("NetFTCalibration", "counts_per_force", self.counts_per_force)
        _positive("NetFTCalibration", "counts_per_torque", self.counts_per_torque)
        if self.rdt_rate_hz is not None:
            _positive("NetFTCalibration", "rdt_rate_hz", self.rdt_rate_hz)


def netft_calibration_from_xml(
    text: str | bytes, *, source: str = "netftapi2.xml"
) -> NetFTCalibration:
    """The calibration in the text of a Net F/T ``netftapi2.xml``.

    Reads ``cfgcpf`` and ``cfgcpt`` (counts per force and torque unit),
    ``scfgfu`` and ``scfgtu`` (those units, which must be ``N`` and ``N-m``)
    and, when present, ``comrdtrate`` (Hz). Nothing is fetched from the
    network: save ``http://<box>/netftapi2.xml`` and pass its text.

    Args:
        text: the XML document.
        source: where it came from, for error messages.

    Raises:
        FileFormatError: the text is not well-formed XML.
        ConfigError: an element is missing or empty, a number is not a
            finite positive number, or a unit is not N / N-m (set the box's
            units to N and N-m on its configuration page).
    """
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise FileFormatError(
            f"{source}: not well-formed XML ({exc}); expected the Net F/T's netftapi2.xml"
        ) from exc

    def field(tag: str, meaning: str, required: bool = True) -> str | None:
        el = root if root.tag == tag else root.find(f".//{tag}")
        value = None if el is None or el.text is None else el.text.strip()
        if not value and required:
            raise ConfigError(
                f"{source}: missing or empty element <{tag}> ({meaning}); "
                "expected the Net F/T's netftapi2.xml, which has it"
            )
        return value or None

    def number(tag: str, value: str) -> float:
        try:
            x = float(value)
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and x > 0):
            raise ConfigError(f"{source}: <{tag}>: expected a finite number > 0, got {value!r}")
        return x

    force_unit = field("scfgfu", "the force unit")
    torque_unit = field("scfgtu", "the torque unit")
    if force_unit not in _FORCE_UNITS:
        raise ConfigError(
            f"{source}: <scfgfu>: expected the force unit 'N', found {force_unit!r}; "
            "set the box's force unit to N (its counts per unit would otherwise not be per N)"
        )
    if torque_unit not in _TORQUE_UNITS:
        raise ConfigError(
            f"{source}: <scfgtu>: expected the torque unit 'N-m', found {torque_unit!r}; "
            "set the box's torque unit to N-m"
        )
    cpf = number("cfgcpf", field("cfgcpf", "counts per force unit") or "")
    cpt = number("cfgcpt", field("cfgcpt", "counts per torque unit") or "")
    rate = field("comrdtrate", "RDT output rate, Hz", required=False)
    return NetFTCalibration(
        counts_per_force=cpf,
        counts_per_torque=cpt,
        rdt_rate_hz=None if rate is None else number("comrdtrate", rate),
    )


def load_netft_calibration(path: str | Path) -> NetFTCalibration:
    """The calibration in a saved ``netftapi2.xml`` file (see :func:`netft_calibration_from_xml`).

    Raises:
        MissingFileError: no such file.
    """
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"load_netft_calibration: no file {str(p)!r}")
    return netft_calibration_from_xml(p.read_bytes(), source=str(p))


# ---------------------------------------------------------------------------
# The real box.
# ---------------------------------------------------------------------------

_NAN_WRENCH = np.full(6, np.nan)
_NAN_WRENCH.setflags(write=False)


class NetFTSource(ClosesOnExit):
    """The wrist wrench streamed by an ATI Net F/T box over RDT (UDP).

    Opens a non-blocking UDP socket to ``host:port`` and sends the start
    request at once. Each :meth:`read` drains every datagram waiting (at most
    1024), keeps the newest record, and never blocks, so it can sit in a real
    robot's 1 kHz callback. Not thread-safe: one loop reads it.

    Counters: a gap in ``rdt_sequence`` adds to :attr:`lost_samples`; a
    record with a nonzero status word, or a malformed datagram, adds to
    :attr:`bad_samples` (and is delivered with ``ok=False`` and a NaN
    wrench); a record not newer than the last one (reordered or duplicated
    by the network) is dropped and counted in :attr:`late_samples`.

    UDP cannot tell a missing or unreachable box at construction. Watch
    :meth:`is_stale`: it turns true once nothing arrived for longer than
    ``stale_after_s`` (counted from the start request); :meth:`start` asks
    again. :meth:`wait_for_sample` blocks with a timeout, for start-up. A
    local error the kernel reports (an ICMP port-unreachable on a connected
    socket, no route) raises :class:`~handoverkit.errors.SensorError` naming
    ``host:port``.

    Args:
        host: the box's IPv4 address or host name.
        port: its RDT port.
        counts_per_force: counts per N, the box's ``cfgcpf`` (see
            :func:`load_netft_calibration`; :data:`ATI_TYPICAL_COUNTS_PER_UNIT`
            is common but must be checked).
        counts_per_torque: counts per N m, the box's ``cfgcpt``.
        streaming: one of :data:`STREAMING_COMMANDS` (``"realtime"``: one record
            per datagram; ``"buffered"``: several).
        sample_count: records to ask for, 0 for until :meth:`close`.
        stale_after_s: silence after which :meth:`is_stale` is true, s. The
            default, 50 ms, is 50 missed records at 1 kHz and about a tenth of
            a human handover's 300-500 ms transfer (seed 000 II-A).
        clock: the monotonic clock that stamps samples and measures staleness, s.

    Raises:
        ConfigError: a bad setting, or a host name that does not resolve.
        SensorError: the socket cannot be opened or the request not sent.
    """

    def __init__(
        self,
        host: str,
        port: int = NETFT_PORT,
        *,
        counts_per_force: float,
        counts_per_torque: float,
        streaming: str = "realtime",
        sample_count: int = 0,
        stale_after_s: float = 0.05,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not isinstance(host, str) or not host.strip():
            raise ConfigError(f"NetFTSource.host: expected a non-empty address, got {host!r}")
        _check_port("NetFTSource.port", port)
        cpf = _positive("NetFTSource", "counts_per_force", counts_per_force, "counts per N, cfgcpf")
        cpt = _positive(
            "NetFTSource", "counts_per_torque", counts_per_torque, "counts per N m, cfgcpt"
        )
        if streaming not in STREAMING_COMMANDS:
            raise ConfigError(
                f"NetFTSource.streaming: expected one of {sorted(STREAMING_COMMANDS)}, "
                f"got {streaming!r}"
            )
        if not _int_in(sample_count, 0, _UINT32 - 1):
            raise ConfigError(
                f"NetFTSource.sample_count: expected an integer in [0, 2**32), got {sample_count!r}"
            )
        self._stale_after_s = _positive("NetFTSource", "stale_after_s", stale_after_s)
        self._host = host
        self._port = int(port)
        self._where = f"{host}:{self._port}"
        self._counts_per_force = cpf
        self._counts_per_torque = cpt
        self._counts_per_unit = np.array([cpf, cpf, cpf, cpt, cpt, cpt])
        self._start_command = STREAMING_COMMANDS[streaming]
        self._sample_count = int(sample_count)
        self._clock = clock
        self._buf = bytearray(_MAX_DATAGRAM_BYTES)
        self._view = memoryview(self._buf)
        self._last_sequence: int | None = None
        self._last_receive_s = -math.inf
        self._t_start_s = -math.inf
        self._received = self._lost = self._bad = self._late = 0
        self._closed = False

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.connect((host, self._port))
        except socket.gaierror as exc:
            sock.close()
            raise ConfigError(
                f"NetFTSource: cannot resolve host {host!r} (port {self._port}): {exc}"
            ) from exc
        except OSError as exc:
            sock.close()
            raise SensorError(
                f"NetFTSource {self._where}: cannot open a UDP socket: {exc}"
            ) from exc
        self._sock = sock
        try:
            self.start()
        except BaseException:
            sock.close()
            self._closed = True
            raise

    @classmethod
    def from_calibration(
        cls, host: str, calibration: NetFTCalibration, port: int = NETFT_PORT, **kwargs: Any
    ) -> NetFTSource:
        """A source scaled by a :class:`NetFTCalibration` (from the box's ``netftapi2.xml``)."""
        return cls(
            host,
            port,
            counts_per_force=calibration.counts_per_force,
            counts_per_torque=calibration.counts_per_torque,
            **kwargs,
        )

    # -- what the loop calls ------------------------------------------------

    def read(self) -> WrenchSample | None:
        """The newest sample received since the last call, or ``None``; never blocks.

        Raises:
            SensorError: the source is closed, or the kernel reported an error
                for the socket (for instance ICMP port-unreachable: nothing
                listens at ``host:port``).
        """
        if self._closed:
            raise SensorError(f"NetFTSource {self._where}: read() after close()")
        newest: WrenchSample | None = None
        recv_into = self._sock.recv_into
        for _ in range(_MAX_DATAGRAMS_PER_READ):
            try:
                n = recv_into(self._buf)
            except BlockingIOError:
                break
            except OSError as exc:
                raise self._error("receive from", exc) from exc
            t_s = self._clock()
            self._last_receive_s = t_s
            sample = self._parse(n, t_s)
            if sample is not None:
                newest = sample
        return newest

    def is_stale(self, now_s: float | None = None) -> bool:
        """Whether nothing arrived for longer than ``stale_after_s`` (since the start request).

        Args:
            now_s: the time on the source's clock, s; the clock's now by default.
        """
        now = self._clock() if now_s is None else now_s
        return now - max(self._last_receive_s, self._t_start_s) > self._stale_after_s

    def close(self) -> None:
        """Ask the box to stop streaming (best effort) and close the socket; idempotent."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError):
            self._sock.send(encode_rdt_request(RdtCommand.STOP))
        self._sock.close()

    # -- commands -----------------------------------------------------------

    def start(self) -> None:
        """Send the streaming request (again): forget pending datagrams and the sequence.

        Call it when :meth:`is_stale` says the stream went quiet (a box that
        rebooted does not resume streaming by itself).
        """
        self._check_open()
        for _ in range(_MAX_DATAGRAMS_PER_READ):  # old ones would read as late after a restart
            try:
                self._sock.recv_into(self._buf)
            except OSError:  # nothing left (BlockingIOError), or a stale ICMP error
                break
        self._last_sequence = None
        self._send(self._start_command, self._sample_count)
        self._t_start_s = self._clock()

    def bias(self) -> None:
        """Send the software bias (tare): the box subtracts its current reading from later records.

        The box applies it on receipt, so records already in flight are not
        biased. Tare with nothing held (the load-share estimator's own
        calibration window is separate from this).
        """
        self._send(RdtCommand.SET_SOFTWARE_BIAS)

    def reset_threshold_latch(self) -> None:
        """Clear the box's latched threshold (monitoring condition) state."""
        self._send(RdtCommand.RESET_THRESHOLD_LATCH)

    def wait_for_sample(self, timeout_s: float = 1.0) -> WrenchSample:
        """Block until a sample arrives (start-up, tests); not for the 1 kHz loop.

        Raises:
            SensorError: nothing within ``timeout_s`` (naming ``host:port``), or
                a socket error from :meth:`read`.
        """
        _positive("NetFTSource.wait_for_sample", "timeout_s", timeout_s)
        deadline = time.monotonic() + timeout_s
        while True:
            sample = self.read()
            if sample is not None:
                return sample
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise SensorError(
                    f"NetFTSource {self._where}: no RDT record within {timeout_s} s; check "
                    "the box's address and power, the link, and that nothing drops UDP "
                    f"port {self._port} (UDP reports no error for a missing box)"
                )
            select.select([self._sock], [], [], remaining)

    # -- state ----------------------------------------------------------------

    @property
    def host(self) -> str:
        """The box's address."""
        return self._host

    @property
    def port(self) -> int:
        """The box's RDT port."""
        return self._port

    @property
    def counts_per_force(self) -> float:
        """Counts per N."""
        return self._counts_per_force

    @property
    def counts_per_torque(self) -> float:
        """Counts per N m."""
        return self._counts_per_torque

    @property
    def received_samples(self) -> int:
        """Records received (late ones included; malformed datagrams not)."""
        return self._received

    @property
    def lost_samples(self) -> int:
        """Records missing from gaps in ``rdt_sequence`` (a late arrival stays counted)."""
        return self._lost

    @property
    def bad_samples(self) -> int:
        """Records with a nonzero status word, plus malformed datagrams."""
        return self._bad

    @property
    def late_samples(self) -> int:
        """Records dropped because they were not newer than the last one."""
        return self._late

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def fileno(self) -> int:
        """The socket's descriptor (for a selector or an event loop)."""
        return self._sock.fileno()

    def __repr__(self) -> str:
        return f"NetFTSource({self._host!r}, {self._port})"

    # -- internals ------------------------------------------------------------

    def _parse(self, n: int, t_s: float) -> WrenchSample | None:
        """The newest sample in the datagram of ``n`` bytes in the buffer (None if all late)."""
        if n == 0 or n % RDT_RECORD.size:
            self._bad += 1
            return WrenchSample(t_s, _NAN_WRENCH, -1, False)
        newest: tuple[Any, ...] | None = None
        for u in RDT_RECORD.iter_unpack(self._view[:n]):
            self._received += 1
            seq = u[0]
            if self._last_sequence is not None:
                step = (seq - self._last_sequence) % _UINT32
                if step == 0 or step >= _UINT32 // 2:
                    self._late += 1
                    continue
                self._lost += step - 1
            self._last_sequence = seq
            if u[2]:
                self._bad += 1
            newest = u
        if newest is None:
            return None
        seq, status = newest[0], newest[2]
        if status:
            return WrenchSample(t_s, _NAN_WRENCH, seq, False, status)
        wrench = np.array(newest[3:9], dtype=float) / self._counts_per_unit
        wrench.setflags(write=False)
        return WrenchSample(t_s, wrench, seq, True)

    def _send(self, command: int, sample_count: int = 0) -> None:
        self._check_open()
        try:
            self._sock.send(encode_rdt_request(command, sample_count))
        except OSError as exc:
            raise self._error(f"send {RdtCommand(command).name} to", exc) from exc

    def _check_open(self) -> None:
        if self._closed:
            raise SensorError(f"NetFTSource {self._where}: used after close()")

    def _error(self, what: str, exc: OSError) -> SensorError:
        hint = ""
        if isinstance(exc, ConnectionRefusedError):
            hint = " (ICMP port unreachable: nothing listens there; is it the Net F/T's address?)"
        return SensorError(f"NetFTSource: cannot {what} {self._where}: {exc}{hint}")


# ---------------------------------------------------------------------------
# The loopback double.
# ---------------------------------------------------------------------------

_IDLE_POLL_S = 0.01
"""How often the fake's thread looks at its stop flag when nothing else wakes it, s."""


class FakeNetFT(ClosesOnExit):
    """A Net F/T box on 127.0.0.1: answers RDT requests, for tests and for work without a box.

    A UDP server on an ephemeral loopback port (:attr:`port`), served by one
    background thread. A start request (any of :data:`STREAMING_COMMANDS`)
    makes its sender the client and restarts ``rdt_sequence`` at 1; stop ends
    the stream; the software bias subtracts the current wrench (in counts)
    from every later record; the threshold latch reset is accepted and logged.
    Requests with a wrong header or length are ignored, as a box would.

    Records go out either at ``rate_hz`` from the thread (the applied wrench
    of :meth:`set_wrench`; in buffered mode ``records_per_datagram`` records
    per datagram) or, for deterministic tests, one datagram per call of
    :meth:`send`, :meth:`send_buffered` or :meth:`send_raw`.

    Args:
        counts_per_force: counts per N used to encode forces.
        counts_per_torque: counts per N m used to encode torques.
        rate_hz: the record rate of the thread's stream, Hz; None: only on demand.
        records_per_datagram: records per datagram of a buffered stream.

    Always :meth:`close` it (or use ``with``): that stops and joins the thread.
    """

    host = "127.0.0.1"

    def __init__(
        self,
        *,
        counts_per_force: float = ATI_TYPICAL_COUNTS_PER_UNIT,
        counts_per_torque: float = ATI_TYPICAL_COUNTS_PER_UNIT,
        rate_hz: float | None = None,
        records_per_datagram: int = 4,
    ) -> None:
        self._cpf = _positive("FakeNetFT", "counts_per_force", counts_per_force)
        self._cpt = _positive("FakeNetFT", "counts_per_torque", counts_per_torque)
        self._rate_hz = None if rate_hz is None else _positive("FakeNetFT", "rate_hz", rate_hz)
        if not _int_in(records_per_datagram, 1, _MAX_RECORDS_PER_DATAGRAM):
            raise ConfigError(
                "FakeNetFT.records_per_datagram: expected an integer in "
                f"[1, {_MAX_RECORDS_PER_DATAGRAM}], got {records_per_datagram!r}"
            )
        self._per_datagram = int(records_per_datagram)
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._counts = np.zeros(6, dtype=np.int64)
        self._bias_counts = np.zeros(6, dtype=np.int64)
        self._status = 0
        self._client: tuple[str, int] | None = None
        self._command: RdtCommand | None = None  # the streaming command in force, None: stopped
        self._remaining = 0  # records left of a sample_count request; 0: unlimited
        self._sequence = 0
        self._ft_sequence = 0
        self._commands: list[int] = []
        self._stop = threading.Event()
        self._closed = False

        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((self.host, 0))
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self.port: int = self._sock.getsockname()[1]
        """The ephemeral UDP port it listens on."""
        self._thread = threading.Thread(
            target=self._serve, name=f"FakeNetFT-{self.port}", daemon=True
        )
        self._thread.start()

    # -- what a test drives ---------------------------------------------------

    def set_wrench(self, wrench: object, status: int = 0) -> None:
        """The wrench the sensor feels now (N, N m) and the status word of later records."""
        counts = counts_from_wrench(wrench, self._cpf, self._cpt)
        _check_uint("FakeNetFT status", status, 32)
        with self._lock:
            self._counts = counts
            self._status = int(status)

    def send(self, wrench: object | None = None, status: int = 0, timeout_s: float = 1.0) -> int:
        """Send one record now: ``wrench`` (or the current one) with ``status``.

        ``wrench`` becomes the current wrench (the one a bias removes). Waits
        up to ``timeout_s`` for a client to be streaming.

        Returns:
            The record's ``rdt_sequence``.

        Raises:
            SensorError: no client is streaming within ``timeout_s``.
        """
        wrenches = None if wrench is None else np.asarray(wrench, dtype=float)[None, :]
        return self._send_records(wrenches, 1, status, timeout_s)

    def send_buffered(self, wrenches: object, status: int = 0, timeout_s: float = 1.0) -> int:
        """Send the (n, 6) ``wrenches`` as n records of one datagram; returns the last sequence."""
        w = np.asarray(wrenches, dtype=float)
        if w.ndim != 2 or w.shape[1] != 6 or not 1 <= len(w) <= _MAX_RECORDS_PER_DATAGRAM:
            raise InputError(
                f"FakeNetFT.send_buffered: expected (n, 6) wrenches with 1 <= n <= "
                f"{_MAX_RECORDS_PER_DATAGRAM}, got shape {w.shape}"
            )
        return self._send_records(w, len(w), status, timeout_s)

    def send_raw(self, data: bytes, timeout_s: float = 1.0) -> None:
        """Send ``data`` as one datagram to the client (malformed datagrams for tests)."""
        with self._changed:
            client = self._wait_client(timeout_s)
            self._sock.sendto(data, client)

    def drop_records(self, n: int = 1) -> None:
        """Advance the sequence as if ``n`` records had been sent and lost in the network."""
        if not _int_in(n, 0, _UINT32):
            raise InputError(f"FakeNetFT.drop_records: expected an integer >= 0, got {n!r}")
        with self._lock:
            self._sequence = (self._sequence + int(n)) % _UINT32
            self._ft_sequence = (self._ft_sequence + int(n)) % _UINT32

    def wait_for_command(self, command: int, count: int = 1, timeout_s: float = 1.0) -> bool:
        """Wait until ``command`` has been received ``count`` times in all; False on timeout."""
        with self._changed:
            return self._changed.wait_for(
                lambda: self._commands.count(command) >= count, timeout=timeout_s
            )

    # -- state ----------------------------------------------------------------

    @property
    def address(self) -> tuple[str, int]:
        """``(host, port)`` to give :class:`NetFTSource`."""
        return (self.host, self.port)

    @property
    def streaming(self) -> bool:
        """Whether a client's streaming request is in force."""
        with self._lock:
            return self._command is not None

    @property
    def commands(self) -> tuple[int, ...]:
        """The command of every well-formed request received, in order."""
        with self._lock:
            return tuple(self._commands)

    @property
    def running(self) -> bool:
        """Whether the server thread is alive."""
        return self._thread.is_alive()

    def close(self) -> None:
        """Stop and join the server thread, then close the socket; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        with self._changed:
            self._changed.notify_all()
        self._thread.join(timeout=5.0)
        self._sock.close()

    def __repr__(self) -> str:
        return f"FakeNetFT(port={self.port})"

    # -- internals ------------------------------------------------------------

    def _send_records(
        self, wrenches: np.ndarray | None, n: int, status: int, timeout_s: float
    ) -> int:
        counts = None if wrenches is None else counts_from_wrench(wrenches, self._cpf, self._cpt)
        _check_uint("FakeNetFT status", status, 32)
        with self._changed:
            client = self._wait_client(timeout_s)
            if counts is not None:
                self._counts = counts[-1]
            rows = [self._counts] * n if counts is None else list(counts)
            records = self._records(rows, int(status))
            self._sock.sendto(encode_rdt_records(records), client)
            return records[-1].rdt_sequence

    def _wait_client(self, timeout_s: float) -> tuple[str, int]:
        """The streaming client's address (call with the lock held)."""
        if self._closed:
            raise SensorError(f"FakeNetFT {self.host}:{self.port}: used after close()")
        if not self._changed.wait_for(
            lambda: self._command is not None or self._stop.is_set(), timeout=timeout_s
        ):
            raise SensorError(
                f"FakeNetFT {self.host}:{self.port}: no client requested streaming "
                f"within {timeout_s} s"
            )
        if self._client is None or self._command is None:
            raise SensorError(f"FakeNetFT {self.host}:{self.port}: closed while waiting")
        return self._client

    def _records(self, rows: Sequence[np.ndarray], status: int) -> list[RdtRecord]:
        """Number, bias and count down ``rows`` of counts (call with the lock held)."""
        if self._remaining:
            rows = rows[: self._remaining]
        out = []
        for row in rows:
            self._sequence = (self._sequence + 1) % _UINT32
            self._ft_sequence = (self._ft_sequence + 1) % _UINT32
            c = np.clip(row - self._bias_counts, _INT32_MIN, _INT32_MAX)
            out.append(
                RdtRecord(
                    self._sequence,
                    self._ft_sequence,
                    status,
                    (int(c[0]), int(c[1]), int(c[2]), int(c[3]), int(c[4]), int(c[5])),
                )
            )
        if self._remaining:
            self._remaining -= len(out)
            if self._remaining == 0:
                self._command = None  # the requested samples are sent: the stream ends
        return out

    def _serve(self) -> None:
        period_s = None
        if self._rate_hz is not None:
            period_s = self._per_datagram_now() / self._rate_hz
        next_s = time.monotonic()
        while not self._stop.is_set():
            streaming = self._rate_hz is not None and self.streaming
            timeout = max(0.0, next_s - time.monotonic()) if streaming else _IDLE_POLL_S
            try:
                readable, _, _ = select.select([self._sock], [], [], min(timeout, _IDLE_POLL_S))
                if readable:
                    if self._handle_requests():
                        next_s = time.monotonic()  # a (re)start streams its first record now
                        if self._rate_hz is not None:
                            period_s = self._per_datagram_now() / self._rate_hz
                if streaming and period_s is not None and time.monotonic() >= next_s:
                    self._stream_once()
                    next_s = max(next_s + period_s, time.monotonic() - period_s)
            except OSError:  # a transient socket error must not kill the server
                self._stop.wait(_IDLE_POLL_S)

    def _per_datagram_now(self) -> int:
        with self._lock:
            return self._per_datagram if self._command is RdtCommand.START_BUFFERED else 1

    def _handle_requests(self) -> bool:
        """Apply every pending request; True when one (re)started a stream."""
        started = False
        while True:
            try:
                data, sender = self._sock.recvfrom(_MAX_DATAGRAM_BYTES)
            except BlockingIOError:
                return started
            try:
                command, sample_count = decode_rdt_request(data)
            except InputError:
                continue  # not a request: ignored, as the box does
            with self._changed:
                if command in _START_COMMANDS:
                    self._client = (sender[0], sender[1])
                    self._command = RdtCommand(command)
                    self._remaining = sample_count
                    self._sequence = 0
                    started = True
                elif command == RdtCommand.STOP:
                    self._command = None
                elif command == RdtCommand.SET_SOFTWARE_BIAS:
                    self._bias_counts = self._counts.copy()
                self._commands.append(command)
                self._changed.notify_all()

    def _stream_once(self) -> None:
        with self._changed:
            if self._command is None or self._client is None:
                return
            n = self._per_datagram if self._command is RdtCommand.START_BUFFERED else 1
            records = self._records([self._counts] * n, self._status)
            self._sock.sendto(encode_rdt_records(records), self._client)
            self._changed.notify_all()


# ---------------------------------------------------------------------------
# Checks of settings.
# ---------------------------------------------------------------------------


def _positive(owner: str, name: str, value: object, meaning: str = "") -> float:
    """``value`` as a float, or a ConfigError unless it is a finite real number > 0."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        x = float(value)
        if math.isfinite(x) and x > 0:
            return x
    what = f" ({meaning})" if meaning else ""
    raise ConfigError(f"{owner}.{name}: expected a finite number > 0{what}, got {value!r}")


def _int_in(value: object, lo: int, hi: int) -> bool:
    """Whether ``value`` is an integer (Python or numpy, not a bool) in ``[lo, hi]``."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return lo <= int(value) <= hi
    return False


def _check_port(name: str, port: object) -> None:
    if not _int_in(port, 1, 65535):
        raise ConfigError(f"{name}: expected an integer UDP port in [1, 65535], got {port!r}")


def _check_uint(name: str, value: object, bits: int) -> None:
    if not _int_in(value, 0, (1 << bits) - 1):
        raise InputError(f"{name}: expected an integer in [0, 2**{bits}), got {value!r}")
