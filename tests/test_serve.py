"""handoverkit serve: the simulated handover world behind the libfranka protocol (issue 12).

The server runs as ``handoverkit serve`` in its own process on 127.0.0.2 (the
libfranka loopback tests use 127.0.0.1); the client is pylibfranka in this
one, through :func:`~handoverkit.hardware.franka.run_franka`.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from handoverkit.party import Command, Role

pytest.importorskip("franky_sim")
pytest.importorskip("pylibfranka")

HOST = "127.0.0.2"


class Hold:
    """Holds its start pose with the grip closed (a client that does no handover)."""

    role = Role.GIVER

    def reset(self, obs):
        self.p, self.q = obs.p_world_ee.copy(), obs.q_world_ee.copy()

    def step(self, obs):
        k = np.array([600.0] * 3 + [30.0] * 3)
        return Command(p_world_target=self.p, q_world_target=self.q, stiffness=k, grip_force_N=20.0)


def test_a_libfranka_client_drives_the_served_world_in_lockstep(tmp_path):
    from handoverkit.hardware.franka import FrankaParams, run_franka
    from handoverkit.recording import read_trial

    cmd = [sys.executable, "-m", "handoverkit.cli", "serve", "r2h", "--host", HOST,
           "--seed", "0", "--timeout", "2.5", "--quiet", "--out", str(tmp_path)]  # fmt: skip
    server = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = server.stdout.readline()
        assert line.startswith("serving r2h on libfranka://"), (line, server.stderr.read())
        run = run_franka(
            Hold(), HOST, params=FrankaParams(joint_limits="panda"), duration_s=2.0, go_at_s=None
        )
        out, err = server.communicate(timeout=120)
    finally:
        server.kill()
    assert server.returncode == 0, err
    assert run.stats["stopped_by"] == "duration", run.stats
    served = read_trial(tmp_path / "trial.mcap")
    # Lockstep: every client cycle is a world tick; the world ran on, frozen after.
    ticks = served.meta["served"]["client_ticks"]
    assert abs(ticks - run.stats["cycles"]) <= 2, (ticks, run.stats["cycles"])
    # The client holds the served arm: its TCP, seen by the client, stays put.
    p = np.asarray(run.trial.series("/giver/ee/pose").values)[:, :3]
    assert np.linalg.norm(p[-1] - p[0]) < 0.01
    # The served external wrench is the wrist sensor's less the hand: about the
    # bottle's weight, straight down in the base frame (before the person comes).
    from handoverkit.spatial import matrix_from_quat

    ws = run.trial.series("/giver/ft/wrench")
    t_w, w = np.asarray(ws.t), np.asarray(ws.values)
    q = np.asarray(run.trial.series("/giver/ee/pose").values)[:, 3:7]
    alone = np.flatnonzero((t_w > 0.3) & (t_w < 0.7))
    f_base = np.median([matrix_from_quat(q[i]) @ w[i, :3] for i in alone], axis=0)
    # Within the sensor's bias (0.5 N a channel) and the hand's modelled weight
    # (the simulated hand reads 1.5 N lighter than HandParams says).
    weight = 0.556 * 9.81
    assert f_base[2] == pytest.approx(-weight, abs=2.5), f_base
    assert math.hypot(f_base[0], f_base[1]) < 3.0, f_base
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["controller"] == "libfranka-client"
    assert set(json.loads(out.strip().splitlines()[-1])) == {"success", "failure", "total_time_s"}
