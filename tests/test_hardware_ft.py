"""The ATI Net F/T RDT source against its loopback double: wire format, scaling, faults, timing."""

from __future__ import annotations

import math
import select
import socket
import threading
import time

import numpy as np
import pytest

from handoverkit.errors import (
    ConfigError,
    FileFormatError,
    InputError,
    MissingFileError,
    SensorError,
)
from handoverkit.hardware.ft import (
    FakeNetFT,
    NetFTCalibration,
    NetFTSource,
    RdtCommand,
    RdtRecord,
    WrenchSample,
    WrenchSource,
    counts_from_wrench,
    decode_rdt_records,
    decode_rdt_request,
    encode_rdt_records,
    encode_rdt_request,
    load_netft_calibration,
    netft_calibration_from_xml,
    wrench_from_counts,
)

CPF = 1_000_000.0  # counts/N
CPT = 250_000.0  # counts/(N m): unlike CPF, so swapped force and torque scaling shows
W = np.array([1.5, -2.25, 9.81, 0.125, -0.5, 0.02])  # N, N m; whole counts at CPF, CPT


@pytest.fixture
def fake():
    with FakeNetFT(counts_per_force=CPF, counts_per_torque=CPT) as f:
        yield f


@pytest.fixture
def source(fake):
    with NetFTSource(fake.host, fake.port, counts_per_force=CPF, counts_per_torque=CPT) as s:
        yield s


def _read_until(source: NetFTSource, sequence: int, timeout_s: float = 1.0) -> list[WrenchSample]:
    """Every sample read until the one numbered ``sequence`` (polling with a deadline)."""
    samples: list[WrenchSample] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        s = source.read()
        if s is not None:
            samples.append(s)
            if s.sequence == sequence:
                return samples
        else:
            select.select([source], [], [], 0.01)
    raise AssertionError(f"sample {sequence} never came; read {[s.sequence for s in samples]}")


def _settle(source: NetFTSource) -> None:
    """Wait until a datagram is pending, and a moment for the rest sent with it."""
    assert select.select([source], [], [], 1.0)[0], "nothing arrived"
    time.sleep(0.002)


# -- the wire format -----------------------------------------------------------


def test_a_hand_built_record_decodes_to_known_newtons_and_newton_metres():
    counts = (1_500_000, -2_250_000, 9_810_000, 31_250, -125_000, 5_000)
    raw = b"".join(
        [(7).to_bytes(4, "big"), (42).to_bytes(4, "big"), (0).to_bytes(4, "big")]
        + [c.to_bytes(4, "big", signed=True) for c in counts]
    )
    (record,) = decode_rdt_records(raw)
    assert record == RdtRecord(7, 42, 0, counts)
    wrench = wrench_from_counts(record.counts, CPF, CPT)
    np.testing.assert_allclose(wrench, W, rtol=0, atol=1e-9)  # scale and sign per axis
    assert encode_rdt_records([record]) == raw
    np.testing.assert_array_equal(counts_from_wrench(wrench, CPF, CPT), counts)
    # Batched: leading dimensions pass through.
    batch = wrench_from_counts(np.array([counts, counts]), CPF, CPT)
    assert batch.shape == (2, 6)
    np.testing.assert_allclose(batch[1], W, atol=1e-9)


def test_requests_are_big_endian_with_the_0x1234_header():
    assert encode_rdt_request(RdtCommand.START_REALTIME) == bytes.fromhex("1234000200000000")
    assert encode_rdt_request(RdtCommand.SET_SOFTWARE_BIAS, 5) == bytes.fromhex("1234004200000005")
    assert decode_rdt_request(encode_rdt_request(RdtCommand.START_BUFFERED, 100)) == (3, 100)
    with pytest.raises(InputError, match="header"):
        decode_rdt_request(bytes.fromhex("4321000200000000"))
    with pytest.raises(InputError, match="8 bytes"):
        decode_rdt_request(b"\x12\x34\x00")
    with pytest.raises(InputError, match="sample_count"):
        encode_rdt_request(RdtCommand.START_REALTIME, -1)


@pytest.mark.parametrize("n_bytes", [0, 1, 35, 37, 71])
def test_a_datagram_that_is_not_whole_records_is_rejected(n_bytes):
    with pytest.raises(InputError, match="multiple of 36"):
        decode_rdt_records(b"\x00" * n_bytes)


def test_counts_out_of_the_int32_range_or_nan_are_refused():
    with pytest.raises(InputError, match="int32"):
        counts_from_wrench([3000.0, 0, 0, 0, 0, 0], CPF, CPT)  # 3e9 counts
    with pytest.raises(InputError, match="finite"):
        counts_from_wrench([math.nan, 0, 0, 0, 0, 0], CPF, CPT)


# -- the source against the fake --------------------------------------------------


def test_the_newest_sample_is_read_and_an_empty_read_returns_at_once(fake, source):
    assert isinstance(source, WrenchSource)
    for k in range(3):
        fake.send(W * (k + 1))
    _settle(source)
    s = source.read()
    assert s is not None and s.ok and s.sequence == 3 and s.status == 0
    np.testing.assert_allclose(s.wrench, 3 * W, atol=1e-9)
    assert not s.wrench.flags.writeable
    assert source.received_samples == 3 and source.lost_samples == 0
    t0 = time.perf_counter()
    empties = [source.read() for _ in range(100)]
    assert empties == [None] * 100
    assert time.perf_counter() - t0 < 0.05  # 100 empty reads: no waiting anywhere


def test_a_nonzero_status_is_a_bad_nan_sample(fake, source):
    fake.send(W)
    fake.send(W, status=0x80000000)
    bad = _read_until(source, 2)[-1]
    assert not bad.ok and bad.status == 0x80000000 and bad.sequence == 2
    assert np.all(np.isnan(bad.wrench))
    assert source.bad_samples == 1
    fake.send(W)
    good = _read_until(source, 3)[-1]
    assert good.ok and np.allclose(good.wrench, W, atol=1e-9)
    assert source.bad_samples == 1


def test_a_gap_in_the_sequence_counts_as_lost(fake, source):
    fake.send(W)
    _read_until(source, 1)
    fake.drop_records(3)
    fake.send(W)
    assert _read_until(source, 5)[-1].ok
    assert source.lost_samples == 3 and source.received_samples == 2


def test_the_sequence_wraps_at_2_to_the_32_without_a_loss(fake, source):
    assert fake.wait_for_command(RdtCommand.START_REALTIME)  # a start restarts the sequence
    fake.drop_records(2**32 - 3)
    for _ in range(4):  # 2**32 - 2, 2**32 - 1, 0, 1
        fake.send(W)
    _read_until(source, 1)
    assert source.lost_samples == 0 and source.late_samples == 0
    fake.drop_records(2)
    fake.send(W)
    _read_until(source, 4)
    assert source.lost_samples == 2


def test_a_record_older_than_the_last_is_dropped_as_late(fake, source):
    for _ in range(5):
        fake.send(W)
    _read_until(source, 5)
    fake.send_raw(encode_rdt_records([RdtRecord(2, 2, 0, (1, 1, 1, 1, 1, 1))]))
    _settle(source)
    assert source.read() is None
    assert source.late_samples == 1 and source.lost_samples == 0


def test_bias_makes_the_same_applied_wrench_read_zero(fake, source):
    fake.send(W)
    assert np.allclose(_read_until(source, 1)[-1].wrench, W, atol=1e-9)
    source.bias()
    assert fake.wait_for_command(RdtCommand.SET_SOFTWARE_BIAS)
    fake.send(W)
    np.testing.assert_allclose(_read_until(source, 2)[-1].wrench, 0.0, atol=1e-9)
    delta = np.array([0.0, 0.0, -4.905, 0.0, 0.25, 0.0])  # a 0.5 kg object hung on the hand
    fake.send(W + delta)
    np.testing.assert_allclose(_read_until(source, 3)[-1].wrench, delta, atol=1e-9)


def test_a_buffered_datagram_gives_its_newest_record_and_no_loss(fake, source):
    wrenches = np.outer(np.arange(1.0, 5.0), W)
    assert fake.send_buffered(wrenches) == 4
    s = _read_until(source, 4)
    assert len(s) == 1  # one datagram, one sample: its newest record
    np.testing.assert_allclose(s[0].wrench, 4 * W, atol=1e-9)
    assert source.received_samples == 4 and source.lost_samples == 0


@pytest.mark.parametrize("n_bytes", [0, 35, 37, 72 + 1])
def test_a_malformed_datagram_is_a_bad_sample_not_a_crash(fake, source, n_bytes):
    fake.send_raw(b"\x01" * n_bytes)
    _settle(source)
    s = source.read()
    assert s is not None and not s.ok and s.sequence == -1 and np.all(np.isnan(s.wrench))
    assert source.bad_samples == 1 and source.received_samples == 0
    fake.send(W)
    assert _read_until(source, 1)[-1].ok


def test_a_rate_stream_delivers_the_applied_wrench_in_order():
    with FakeNetFT(counts_per_force=CPF, counts_per_torque=CPT, rate_hz=1000.0) as fake:
        fake.set_wrench(W)
        with NetFTSource(fake.host, fake.port, counts_per_force=CPF, counts_per_torque=CPT) as src:
            samples: list[WrenchSample] = []
            deadline = time.monotonic() + 1.0
            while src.received_samples < 20 and time.monotonic() < deadline:
                s = src.read()
                if s is None:
                    select.select([src], [], [], 0.01)
                else:
                    samples.append(s)
            assert src.received_samples >= 20, src.received_samples
            # Each read gives the newest record: strictly increasing, possibly skipping.
            assert [s.sequence for s in samples] == sorted({s.sequence for s in samples})
            assert all(s.ok and np.allclose(s.wrench, W, atol=1e-9) for s in samples)
            assert src.lost_samples == 0 and not src.is_stale()


def test_a_buffered_stream_honours_the_sample_count():
    with FakeNetFT(
        counts_per_force=CPF, counts_per_torque=CPT, rate_hz=2000.0, records_per_datagram=4
    ) as fake:
        fake.set_wrench(W)
        with NetFTSource(
            fake.host,
            fake.port,
            counts_per_force=CPF,
            counts_per_torque=CPT,
            streaming="buffered",
            sample_count=8,
        ) as src:
            assert fake.wait_for_command(RdtCommand.START_BUFFERED)
            assert _read_until(src, 8)[-1].ok
            assert src.received_samples == 8 and src.lost_samples == 0
            deadline = time.monotonic() + 1.0
            while fake.streaming and time.monotonic() < deadline:
                time.sleep(0.001)
            assert not fake.streaming  # eight records asked, eight sent, then it stopped
            assert src.read() is None


def test_close_stops_the_stream(fake):
    src = NetFTSource(fake.host, fake.port, counts_per_force=CPF, counts_per_torque=CPT)
    fake.send(W)
    src.close()
    src.close()  # idempotent
    assert src.closed
    assert fake.wait_for_command(RdtCommand.STOP) and not fake.streaming
    with pytest.raises(SensorError, match="no client"):
        fake.send(W, timeout_s=0.02)
    with pytest.raises(SensorError, match="close"):
        src.read()


def test_staleness_follows_the_sources_clock(fake):
    now = [100.0]
    with NetFTSource(
        fake.host,
        fake.port,
        counts_per_force=CPF,
        counts_per_torque=CPT,
        stale_after_s=0.05,
        clock=lambda: now[0],
    ) as src:
        assert not src.is_stale()  # just asked: the box gets stale_after_s to answer
        now[0] = 100.06
        assert src.is_stale()
        fake.send(W)
        assert _read_until(src, 1)[-1].t_s == 100.06
        assert not src.is_stale() and not src.is_stale(100.1)
        assert src.is_stale(100.2)


def test_nothing_listening_is_a_sensor_error_naming_host_and_port():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    with NetFTSource("127.0.0.1", port, counts_per_force=CPF, counts_per_torque=CPT) as src:
        with pytest.raises(SensorError, match=f"127.0.0.1:{port}"):
            src.wait_for_sample(timeout_s=0.3)  # ICMP port unreachable, or the timeout


def test_the_fake_ignores_requests_that_are_not_rdt(fake, source):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.sendto(b"hello", fake.address)
        other.sendto(bytes.fromhex("4321000000000000"), fake.address)
    fake.send(W)
    assert _read_until(source, 1)[-1].ok
    assert fake.commands == (RdtCommand.START_REALTIME,)


# -- settings ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"counts_per_force": 0.0}, "counts_per_force"),
        ({"counts_per_force": -1e6}, "counts_per_force"),
        ({"counts_per_force": math.nan}, "counts_per_force"),
        ({"counts_per_force": math.inf}, "counts_per_force"),
        ({"counts_per_force": "1e6"}, "counts_per_force"),
        ({"counts_per_torque": math.nan}, "counts_per_torque"),
        ({"counts_per_torque": True}, "counts_per_torque"),
        ({"port": 0}, "port"),
        ({"port": 65536}, "port"),
        ({"port": -1}, "port"),
        ({"port": 49152.0}, "port"),
        ({"port": True}, "port"),
        ({"host": ""}, "host"),
        ({"streaming": "fast"}, "'buffered', 'multi-unit', 'realtime'"),
        ({"sample_count": -1}, "sample_count"),
        ({"stale_after_s": 0.0}, "stale_after_s"),
        ({"stale_after_s": math.nan}, "stale_after_s"),
    ],
)
def test_bad_settings_are_config_errors_that_name_the_setting(kwargs, match):
    args = {"host": "127.0.0.1", "port": 49152, "counts_per_force": CPF, "counts_per_torque": CPT}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=match) as info:
        NetFTSource(**args)
    assert "expected" in str(info.value)


@pytest.mark.parametrize(
    "kwargs",
    [{"counts_per_force": 0.0}, {"rate_hz": math.nan}, {"records_per_datagram": 0}],
)
def test_bad_fake_settings_are_config_errors(kwargs):
    with pytest.raises(ConfigError, match=next(iter(kwargs))):
        FakeNetFT(**kwargs)


# -- netftapi2.xml -----------------------------------------------------------------

XML = """<?xml version="1.0" encoding="utf-8"?>
<netft>
  <setcfgsel>0</setcfgsel>
  <cfgnam>wrist</cfgnam>
  <cfgcpf> 1000000 </cfgcpf>
  <cfgcpt>250000</cfgcpt>
  <scfgfu>N</scfgfu>
  <scfgtu>N-m</scfgtu>
  <comrdtrate>1000</comrdtrate>
</netft>
"""


def test_the_calibration_is_read_from_netftapi2_xml(tmp_path, fake):
    cal = netft_calibration_from_xml(XML)
    assert cal == NetFTCalibration(counts_per_force=CPF, counts_per_torque=CPT, rdt_rate_hz=1000.0)
    path = tmp_path / "netftapi2.xml"
    path.write_text(XML.replace("N-m", "Nm").replace("<comrdtrate>1000</comrdtrate>", ""))
    cal2 = load_netft_calibration(path)
    assert cal2.counts_per_torque == CPT and cal2.rdt_rate_hz is None
    with NetFTSource.from_calibration(fake.host, cal, fake.port) as src:
        fake.send(W)
        np.testing.assert_allclose(_read_until(src, 1)[-1].wrench, W, atol=1e-9)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("<scfgfu>N</scfgfu>", "<scfgfu>lbf</scfgfu>", "force unit 'N', found 'lbf'"),
        ("<scfgtu>N-m</scfgtu>", "<scfgtu>lbf-in</scfgtu>", "torque unit 'N-m', found 'lbf-in'"),
        ("<cfgcpt>250000</cfgcpt>", "", "<cfgcpt>"),
        ("<cfgcpf> 1000000 </cfgcpf>", "<cfgcpf></cfgcpf>", "<cfgcpf>"),
        ("<cfgcpf> 1000000 </cfgcpf>", "<cfgcpf>-5</cfgcpf>", "cfgcpf.*> 0"),
        ("<comrdtrate>1000</comrdtrate>", "<comrdtrate>fast</comrdtrate>", "comrdtrate"),
    ],
)
def test_a_wrong_unit_or_missing_element_is_a_config_error(old, new, match):
    assert old in XML
    with pytest.raises(ConfigError, match=match):
        netft_calibration_from_xml(XML.replace(old, new))


def test_a_file_that_is_not_xml_or_is_missing_is_refused(tmp_path):
    with pytest.raises(FileFormatError, match=r"netftapi2\.xml"):
        netft_calibration_from_xml("<netft><cfgcpf>1</netft>")
    with pytest.raises(MissingFileError):
        load_netft_calibration(tmp_path / "absent.xml")


# -- the fake's thread ---------------------------------------------------------------


def test_the_fakes_thread_is_gone_after_close():
    fake = FakeNetFT(rate_hz=1000.0)
    name = f"FakeNetFT-{fake.port}"
    with NetFTSource(fake.host, fake.port, counts_per_force=CPF, counts_per_torque=CPF) as src:
        src.wait_for_sample(timeout_s=1.0)
        assert fake.running and name in {t.name for t in threading.enumerate()}
        fake.close()
    assert not fake.running
    assert name not in {t.name for t in threading.enumerate()}
    fake.close()  # idempotent


def test_parse_netft_url():
    from handoverkit.hardware.ft import NETFT_PORT, parse_netft_url

    assert parse_netft_url("netft://192.168.1.1") == ("192.168.1.1", NETFT_PORT)
    assert parse_netft_url("netft://box.lab:50000/") == ("box.lab", 50000)
    for bad in ("udp://1.2.3.4", "netft://", "netft://h:0", "netft://h:port", "netft://a b"):
        with pytest.raises(ConfigError):
            parse_netft_url(bad)
