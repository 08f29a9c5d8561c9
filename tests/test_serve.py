"""handoverkit serve: the simulated handover world behind the libfranka protocol (issue 12).

The README's two commands, each in its own process: ``handoverkit serve r2h``
on 127.0.0.2 (the libfranka loopback tests use 127.0.0.1) and ``handoverkit
run r2h --controller threshold --robot libfranka://127.0.0.2`` as its client,
the partner's tracked hand going from the one to the other over UDP.
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("franky_sim")
pytest.importorskip("pylibfranka")

HOST = "127.0.0.2"


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_threshold_handover_runs_across_the_libfranka_protocol(tmp_path):
    from handoverkit.recording import read_trial
    from handoverkit.spatial import matrix_from_quat

    port = _free_udp_port()
    served, client = tmp_path / "served", tmp_path / "client"
    hk = [sys.executable, "-m", "handoverkit.cli"]
    serve = [*hk, "serve", "r2h", "--host", HOST, "--seed", "0", "--quiet",
             "--tracker-to", f"127.0.0.1:{port}", "--out", str(served)]  # fmt: skip
    run = [*hk, "run", "r2h", "--controller", "threshold", "--robot", f"libfranka://{HOST}",
           "--joint-limits", "panda", "--tracker", f"udp://127.0.0.1:{port}",
           "--seconds", "4.5", "--json", "--out", str(client)]  # fmt: skip
    server = subprocess.Popen(serve, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = server.stdout.readline()
        assert line.startswith("serving r2h on libfranka://"), (line, server.stderr.read())
        done = subprocess.run(run, capture_output=True, text=True, timeout=180)
        out, err = server.communicate(timeout=120)
    finally:
        server.kill()
    assert done.returncode == 0, done.stderr
    assert server.returncode == 0, err
    stats = json.loads(done.stdout)
    assert stats["stopped_by"] == "duration", stats
    # Lockstep: every client cycle answers one world tick, none is skipped (the
    # client's clock is the states' message ids: a re-sent state would show).
    assert stats["late_cycles"] == 0 and stats["control_command_success_rate_min"] == 1.0

    # The world's account: the handover completed, scored as any trial.
    metrics = json.loads((served / "metrics.json").read_text())
    assert metrics["controller"] == "libfranka-client"
    assert metrics["success"] is True, metrics
    assert metrics["passing_time_s"] > 0.0
    printed = json.loads(out.strip().splitlines()[-1])
    assert printed["success"] is True and printed["passing_time_s"] == metrics["passing_time_s"]
    # Each world tick had the client's answer while both ran: after the trial's end
    # the robot is frozen and the server answers alone until the client finishes;
    # a client that finishes first leaves the world to run on with the robot held.
    # (Which ends first depends on the gripper, whose commands take wall-clock time,
    # as on a robot: the release lands 20-600 ms of world time after it is asked.)
    world = read_trial(served / "trial.mcap")
    ticks = world.meta["served"]["client_ticks"]
    both = min(stats["cycles"], 1000.0 * metrics["sim_time_s"])
    assert abs(ticks - both) <= 2, (ticks, stats["cycles"], metrics["sim_time_s"])

    # The client's account, from its own sensing: it approached, released, retracted.
    own = read_trial(client / "trial.mcap")
    phases = list(own.series("/giver/phase").values)
    assert phases == ["calibrate", "approach", "release", "retract"], phases
    # Its wrist wrench is the world's wrist sensor less the hand (HandParams), the
    # bottle's weight as it holds it alone: the sensor's norm, the hand's weight
    # added back, is the world's, sample for sample.
    from handoverkit.hands import get_hand
    from handoverkit.runner import SERVED_HAND

    hand_weight = get_hand(SERVED_HAND).mass_kg * np.array([0.0, 0.0, -9.81])
    ws = own.series("/giver/ft/wrench")
    t_w, w = np.asarray(ws.t), np.asarray(ws.values)
    q = np.asarray(own.series("/giver/ee/pose").values)[:, 3:7]
    alone = np.flatnonzero((t_w > 0.3) & (t_w < 0.7))
    f_base = np.array([matrix_from_quat(q[i]) @ w[i, :3] for i in alone])
    sensed = world.series("/giver/ft/wrench")
    t_s, w_s = np.asarray(sensed.t), np.asarray(sensed.values)
    near = np.searchsorted(t_s, t_w[alone] - 1e-6)
    np.testing.assert_allclose(t_s[near], t_w[alone], atol=1e-6)  # the same ticks
    norm = np.linalg.norm
    np.testing.assert_allclose(
        norm(f_base + hand_weight, axis=1), norm(w_s[near, :3], axis=1), atol=1e-6
    )
    weight = 0.556 * 9.81  # within this seed's sensor bias (its draw: 2 N)
    f = np.median(f_base, axis=0)
    assert f[2] == pytest.approx(-weight, abs=2.5) and math.hypot(f[0], f[1]) < 2.5, f
