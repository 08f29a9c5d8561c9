"""The libfranka backend (issue 12): its pure parts here, its loop on loopback against franky-sim.

The loopback tests start franky-sim (a MuJoCo FR3 behind libfranka's own
protocol) in a subprocess on 127.0.0.1 and drive it with pylibfranka. They
assert outcomes (where the arm went, what the gripper did, why the loop
stopped), never timing: the 2-core CI machine runs the simulator below real
time.
"""

from __future__ import annotations

import json
import time
from types import SimpleNamespace

import numpy as np
import pytest

from handoverkit.errors import ConfigError
from handoverkit.hardware.franka import (
    FR3_JOINT_MAX_RAD,
    FrankaParams,
    SafetyStop,
    check_safety,
    franka_observation,
    franky_sim_server,
    parse_robot_url,
    robot_arrays,
    run_franka,
)
from handoverkit.party import Command, Observation, Role
from handoverkit.spatial import quat_from_axis_angle

HOST = "127.0.0.1"


# --------------------------------------------------------------------------- pure parts


def test_robot_urls_and_settings():
    assert parse_robot_url("libfranka://172.16.0.2") == "172.16.0.2"
    assert parse_robot_url("libfranka://robot.lab/") == "robot.lab"
    for bad in ("172.16.0.2", "libfranka://", "tcp://x", "libfranka://a/b"):
        with pytest.raises(ConfigError, match="libfranka://HOST"):
            parse_robot_url(bad)
    p = FrankaParams()
    assert p.max_torque_rate_Nm_s == 900.0 and p.realtime == "ignore"  # below the 1000 reflex
    imp = p.impedance_params()
    assert imp.torque_limits == (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    assert imp.max_torque_rate == 900.0
    for bad in (
        {"max_torque_rate_Nm_s": 1000.0},
        {"realtime": "soft"},
        {"workspace_min_m": (1.0, 0.0, 0.0), "workspace_max_m": (0.5, 1.0, 1.0)},
        {"gripper_speed_mps": -0.1},
    ):
        with pytest.raises(ConfigError, match="FrankaParams"):
            FrankaParams(**bad)


def _fake_state(p, R, q_joints=None):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    EE_T_K = np.eye(4)
    EE_T_K[2, 3] = 0.05  # the stiffness frame 5 cm along the EE's z
    state = SimpleNamespace(
        O_T_EE=T.ravel(order="F").tolist(),  # libfranka: column-major
        EE_T_K=EE_T_K.ravel(order="F").tolist(),
        q=list(np.zeros(7) if q_joints is None else q_joints),
        dq=[0.1] * 7,
        K_F_ext_hat_K=[0.0, 0.0, -5.0, 0.0, 0.0, 0.0],
    )
    J = np.arange(42, dtype=float).reshape(6, 7)
    model = SimpleNamespace(
        zero_jacobian=lambda s: J.ravel(order="F").tolist(),
        mass=lambda s: (np.eye(7) * 2.0).ravel(order="F").tolist(),
        coriolis=lambda s: [0.0] * 7,
    )
    return state, model, J


def test_the_observation_reads_libfrankas_column_major_state():
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    p = np.array([0.5, 0.1, 0.4])
    state, model, J = _fake_state(p, R)
    a = robot_arrays(state, model)
    np.testing.assert_allclose(a.p_ee, p)
    np.testing.assert_allclose(a.q_ee, quat_from_axis_angle([0.0, 0.0, np.pi / 2]), atol=1e-12)
    np.testing.assert_allclose(a.J, J)
    np.testing.assert_allclose(a.p_K, p + np.array([0.0, 0.0, 0.05]))
    obs = franka_observation(1.5, a, gripper_width_m=0.07, grip_force_N=20.0, grasped=True)
    assert isinstance(obs, Observation) and obs.t_s == 1.5
    np.testing.assert_allclose(obs.twist_world_ee, J @ np.full(7, 0.1))
    np.testing.assert_allclose(obs.wrench_ft, [0.0, 0.0, -5.0, 0.0, 0.0, 0.0])
    # The Franka Hand senses no finger force: the commanded force while it reports a grasp.
    np.testing.assert_array_equal(obs.finger_normal_N, [20.0, 20.0])
    open_obs = franka_observation(1.5, a, grip_force_N=20.0, grasped=False)
    np.testing.assert_array_equal(open_obs.finger_normal_N, [0.0, 0.0])
    ft = np.arange(6.0)
    np.testing.assert_array_equal(franka_observation(0.0, a, wrench_ft=ft).wrench_ft, ft)


def test_safety_stops_near_a_joint_limit_and_outside_the_workspace():
    params = FrankaParams()
    q_ok = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.7])
    state, model, _ = _fake_state(np.array([0.5, 0.0, 0.4]), np.eye(3), q_ok)
    check_safety(robot_arrays(state, model), params)  # fine
    q_near = q_ok.copy()
    q_near[1] = FR3_JOINT_MAX_RAD[1] - 0.01
    state, model, _ = _fake_state(np.array([0.5, 0.0, 0.4]), np.eye(3), q_near)
    with pytest.raises(SafetyStop, match="joint 2"):
        check_safety(robot_arrays(state, model), params)
    state, model, _ = _fake_state(np.array([0.5, 0.0, 1.5]), np.eye(3), q_ok)
    with pytest.raises(SafetyStop, match="workspace"):
        check_safety(robot_arrays(state, model), params)


# --------------------------------------------------------------------------- loopback


@pytest.fixture(scope="module")
def server():
    """franky-sim's MuJoCo FR3 on 127.0.0.1 (TCP 1337 robot, 1338 gripper, UDP state)."""
    pytest.importorskip("franky_sim")
    pytest.importorskip("pylibfranka")
    with franky_sim_server(HOST) as host:
        yield host


class Hold:
    """A test party: holds its start pose plus an offset, with a grip schedule."""

    role = Role.GIVER

    def __init__(self, offset=(0.0, 0.0, 0.0), grips=((0.0, 0.0),), fail_at_s=None):
        self.offset = np.asarray(offset, float)
        self.grips = grips  # (from time s, force N)
        self.fail_at_s = fail_at_s

    def reset(self, obs):
        self.p0, self.q0 = obs.p_world_ee.copy(), obs.q_world_ee.copy()

    def step(self, obs):
        if self.fail_at_s is not None and obs.t_s >= self.fail_at_s:
            raise RuntimeError("the controller failed")
        grip = [f for t0, f in self.grips if obs.t_s >= t0][-1]
        return Command(
            p_world_target=self.p0 + self.offset,
            q_world_target=self.q0,
            stiffness=np.array([600.0, 600.0, 600.0, 30.0, 30.0, 30.0]),
            grip_force_N=grip,
            phase="hold",
        )


def _no_gripper(**kw):
    return FrankaParams(gripper=False, **kw)


def test_the_arm_follows_the_commanded_impedance(server):
    party = Hold(offset=(0.0, 0.0, 0.03))
    run = run_franka(party, server, params=_no_gripper(), duration_s=1.5, go_at_s=None)
    assert run.stats["stopped_by"] == "duration", run.stats
    assert run.stats["cycles"] >= 1400
    pose = run.trial.values("/giver/ee/pose")
    target = party.p0 + party.offset
    assert np.linalg.norm(pose[-1, :3] - target) < 0.01  # 3 cm up, within 1 cm
    assert np.linalg.norm(pose[-1, :3] - party.p0) > 0.02
    tau = run.trial.values("/giver/cmd/torque")
    assert np.max(np.abs(np.diff(tau, axis=0))) <= 0.9 + 1e-9  # 900 N m/s at 1 ms
    # Most commands came back in a state's tau_J_d, a cycle or more later (the rest
    # were overtaken, or too like the one before to tell apart).
    assert run.stats["commands_echoed"] > 0.5 * run.stats["cycles"], run.stats
    assert run.stats["command_to_state_cycles_median"] >= 1


def test_dry_run_writes_no_torque_and_records_what_it_would_have(server):
    party = Hold(offset=(0.0, 0.0, 0.03), grips=((0.0, 20.0),))
    run = run_franka(party, server, params=FrankaParams(dry_run=True), duration_s=1.2)
    pose = run.trial.values("/giver/ee/pose")
    assert np.linalg.norm(pose[-1, :3] - party.p0) < 0.003  # the robot held itself
    assert np.max(np.abs(run.trial.values("/giver/cmd/torque"))) > 1.0  # what it would have sent
    # The gripper is left alone (a 20 N grasp would close it within 0.8 s); the
    # command is recorded.
    widths = run.trial.values("/giver/grip/width")[:, 0]
    assert np.nanmin(widths) > 0.01  # open enough that a grasp would show
    assert np.nanmax(widths) - np.nanmin(widths) < 1e-3, widths[::200]
    assert np.all(run.trial.values("/giver/grip/force_cmd") == 20.0)


def test_an_exception_stops_the_loop_cleanly_and_the_robot_stays_usable(server):
    run = run_franka(Hold(fail_at_s=0.3), server, params=_no_gripper(), duration_s=5.0)
    assert run.stats["stopped_by"].startswith("exception: RuntimeError"), run.stats
    assert run.stats["robot_time_s"] < 1.0
    again = run_franka(Hold(), server, params=_no_gripper(), duration_s=0.2)  # reconnects
    assert again.stats["stopped_by"] == "duration"


def test_leaving_the_workspace_is_a_safety_stop(server):
    # A box that excludes where the arm starts: the first cycle stops it.
    params = _no_gripper(workspace_min_m=(0.7, -0.6, 0.05), workspace_max_m=(0.9, 0.6, 1.0))
    run = run_franka(Hold(), server, params=params, duration_s=2.0)
    assert run.stats["stopped_by"].startswith("safety: TCP"), run.stats


def test_the_gripper_opens_and_closes_on_command(server):
    # Generous windows: the gripper is its own process and its own protocol, in
    # wall-clock time, and the robot's clock runs on without it.
    party = Hold(grips=((0.0, 0.0), (2.5, 20.0)))
    run = run_franka(party, server, params=FrankaParams(), duration_s=5.0, go_at_s=None)
    assert run.stats["stopped_by"] == "duration", run.stats
    w = run.trial.series("/giver/grip/width")
    widths = np.asarray(w.values)[:, 0]
    t = np.asarray(w.t)
    seen = (run.stats["gripper_failures"], widths[::250].round(4).tolist())
    assert np.nanmax(widths[t < 2.5]) > 0.07, seen  # opened on a zero-force command
    assert widths[-1] < 0.02, seen  # closed on the 20 N grasp (nothing between the fingers)
    assert run.stats["gripper_failures"] == 0


def test_handoverkit_run_drives_a_controller_on_the_robot(server, tmp_path, capsys):
    from handoverkit.cli import main
    from handoverkit.recording import read_trial

    url = f"libfranka://{server}"
    argv = ["run", "r2h", "--controller", "threshold", "--robot", url, "--seconds", "0.6"]
    assert main([*argv, "--dry-run", "--json", "--out", str(tmp_path)]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["stopped_by"] == "duration" and stats["cycles"] >= 500
    trial = read_trial(tmp_path / "trial.mcap")  # sensed signals only: no ground truth here
    assert "/giver/ee/pose" in trial and not any(t.startswith("/truth") for t in trial.topics)
    assert main(["run", "h2h", "--robot", url]) != 0  # no robot in h2h
    assert "r2h or h2r" in capsys.readouterr().err


def test_no_robot_and_no_real_time_kernel_are_clear_errors(server, capsys):
    from handoverkit.cli import main

    assert main(["run", "r2h", "--robot", "libfranka://127.0.0.9", "--seconds", "0.3"]) != 0
    assert "no robot answered at 127.0.0.9" in capsys.readouterr().err
    from handoverkit.hardware.franka import _realtime_kernel

    if _realtime_kernel():
        return  # a real-time kernel: enforce is what it should run with
    argv = ["run", "r2h", "--robot", f"libfranka://{server}", "--realtime", "enforce"]
    assert main([*argv, "--seconds", "0.3"]) != 0
    assert "--realtime ignore" in capsys.readouterr().err
    assert main(["run", "r2h", "--robot", f"libfranka://{server}", "--seconds", "0.3"]) == 0


def test_the_fluid_controller_runs_on_the_robot(server, tmp_path, capsys):
    """The learned controller (its packaged model) in the loop, RealtimeConfig by flag."""
    from handoverkit.cli import main
    from handoverkit.recording import read_trial

    argv = ["run", "r2h", "--controller", "fluid", "--robot", f"libfranka://{server}",
            "--seconds", "1.0", "--realtime", "ignore", "--json",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["stopped_by"] == "duration" and stats["cycles"] >= 900, stats
    trial = read_trial(tmp_path / "trial.mcap")
    # No partner in sight: it waits, holding its start pose on the torques it computed.
    assert list(trial.series("/giver/phase").values) == ["wait"]
    assert len(trial.series("/giver/signal/alpha_hat").t) == stats["cycles"]
    p = np.asarray(trial.series("/giver/ee/pose").values)[:, :3]
    assert np.linalg.norm(p[-1] - p[0]) < 0.01


def _send_tracked_hand(port, start, ready, stop):
    """A tracker in its own process: a still hand 35 cm in front of the TCP, at 120 Hz."""
    from handoverkit.hardware.tracker import PoseSender

    with PoseSender("127.0.0.1", port) as tx:
        ready.set()
        while not stop.is_set():
            if start[3] > 0.5:  # the TCP's start is known
                tx.send(np.array(start[:3]) + np.array([0.35, 0.0, 0.0]), [1.0, 0.0, 0.0, 0.0])
            time.sleep(1.0 / 120.0)


def test_a_controller_on_the_robot_reaches_toward_the_tracked_partner(server):
    """threshold as giver: sees the partner's hand over UDP and approaches it."""
    import multiprocessing as mp

    from handoverkit.hardware.franka import RobotController
    from handoverkit.hardware.tracker import UdpPoseSource

    party = RobotController("threshold", Role.GIVER)
    ctx = mp.get_context("spawn")
    start = ctx.Array("d", [0.0, 0.0, 0.0, 0.0])
    stop, ready = ctx.Event(), ctx.Event()
    with UdpPoseSource("127.0.0.1", 0) as tracker:
        first: list[np.ndarray] = []

        class Recorder:
            role = Role.GIVER

            def reset(self, obs):
                first.append(obs.p_world_ee.copy())
                start[:] = [*obs.p_world_ee.tolist(), 1.0]
                party.reset(obs)

            def step(self, obs):
                return party.step(obs)

        # Its own process: a thread here would compete with the 1 kHz loop for the GIL.
        sender = ctx.Process(target=_send_tracked_hand, args=(tracker.port, start, ready, stop))
        sender.start()
        assert ready.wait(60), "the tracker process did not start"
        try:
            # No "calibrate": franky-sim reports no external wrench, so a tared giver
            # would read a load share of zero (nothing in its hand) and wait where it is.
            run = run_franka(
                Recorder(), server, duration_s=3.0, partner_source=tracker, calibrate_at_s=None
            )
        finally:
            stop.set()
            sender.join(10)
    assert run.stats["stopped_by"] == "duration", run.stats
    assert tracker.received > 100
    p = np.asarray(run.trial.series("/giver/ee/pose").values)[:, :3]
    moved = p[-1] - first[0]
    # It stops 0.1 m short of the predicted handover point: about 25 cm toward the hand.
    assert moved[0] > 0.15 and abs(moved[1]) < 0.03, moved
    phases = run.trial.series("/giver/phase").values
    assert "approach" in phases


def test_the_loop_sends_calibrate_then_go(server):
    seen: list[tuple[float, tuple[str, ...]]] = []

    class Cues(Hold):
        def step(self, obs):
            if obs.cues:
                seen.append((obs.t_s, obs.cues))
            return super().step(obs)

    run_franka(Cues(), server, duration_s=0.9)
    assert [c for _, c in seen] == [("calibrate",), ("go",)]
    assert seen[0][0] == pytest.approx(0.3, abs=0.002) and seen[1][0] == pytest.approx(
        0.8, abs=0.002
    )


def test_the_loop_cues_come_when_the_simulation_gives_them():
    """A served world's person starts at the world's go: the client's must be the same."""
    from handoverkit.hardware.franka import CALIBRATE_AT_S, GO_AT_S
    from handoverkit.sim.world import TrialTiming

    timing = TrialTiming()
    assert (CALIBRATE_AT_S, GO_AT_S) == (timing.settle_s, timing.t_go_s) == (0.3, 0.8)


def test_command_echo_measures_the_latency_of_a_known_sequence():
    """Commands echoed one and two cycles late, one overtaken, one repeated."""
    from handoverkit.hardware.franka import CommandEcho

    a, b, c, d = ([float(i)] * 7 for i in range(1, 5))
    echo = CommandEcho()
    echo.read([0.0] * 7, 0, 0.0)  # nothing sent yet: nothing measured
    echo.sent(a, 0, 0.0002)
    echo.read([0.0] * 7, 1, 0.0010)  # a not applied yet
    echo.sent(b, 1, 0.0012)
    echo.read(np.float32(a), 2, 0.0020)  # a, in single precision: 2 cycles, 1.8 ms
    echo.sent(c, 2, 0.0022)
    echo.read(b, 3, 0.0030)  # b: 2 cycles
    echo.sent(d, 3, 0.0032)
    echo.read(d, 4, 0.0040)  # d overtook c: d 1 cycle, c dropped
    echo.read(d, 5, 0.0050)  # d again: already counted
    assert echo.cycles == [2, 2, 1]
    np.testing.assert_allclose(echo.wall_s, [0.0018, 0.0018, 0.0008])
    echo.sent(c, 5, 0.0052)
    echo.sent(c, 6, 0.0062)  # the same again: which of the two shows cannot be told
    echo.read(c, 7, 0.0070)
    assert echo.cycles == [2, 2, 1]
    echo.sent(a, 7, 0.0072)
    echo.read([v + 1e-4 for v in a], 8, 0.0080)  # not a's echo: 1e-4 N m off
    echo.read(a, 9, 0.0090)
    assert echo.cycles == [2, 2, 1, 2]


def test_the_bridge_settings_the_readme_states():
    """Echo tolerance 1e-5 N m; a served state re-sent after 0.2 s; the Franka Hand served."""
    from handoverkit.hardware.franka import CommandEcho
    from handoverkit.runner import SERVED_HAND
    from handoverkit.sim import serve

    assert CommandEcho().tol_Nm == 1e-5
    assert serve._RESEND_S == 0.2
    assert SERVED_HAND == "franka"


def test_the_gripper_process_tries_a_failed_command_again(monkeypatch):
    """A move that fails twice is carried out on its third try; five failed reads end it."""
    import queue

    from handoverkit.hardware import franka

    commands: queue.Queue = queue.Queue()

    class FakeGripper:
        def __init__(self, host, fail_reads=False):
            self.moves, self.reads, self.fail_reads = 0, 0, fail_reads

        def read_once(self):
            self.reads += 1
            if self.fail_reads:
                raise RuntimeError("libfranka: UDP receive: Timeout")
            if self.reads == 8:
                commands.put(None)  # the parent closes
            return SimpleNamespace(width=0.04, is_grasped=False)

        def move(self, width, speed):
            self.moves += 1
            if self.moves <= 2:
                raise RuntimeError("libfranka gripper: command failed")

    fake = FakeGripper("h")
    pf = SimpleNamespace(Gripper=lambda h: fake)
    monkeypatch.setattr(franka, "_import_pylibfranka", lambda: pf)
    state = [float("nan"), 0.0, 0.0, 0.0]
    commands.put(0.0)
    franka._gripper_main("h", commands, state, 0.1, 0.08)
    assert fake.moves == 3  # sent once, tried three times
    assert state[3] == 2 and state[2] == 1.0 and state[0] == 0.04  # two failures, then ok

    gone = FakeGripper("h", fail_reads=True)
    pf = SimpleNamespace(Gripper=lambda h: gone)
    state = [float("nan"), 0.0, 0.0, 0.0]
    franka._gripper_main("h", commands, state, 0.1, 0.08)  # returns: the gripper is gone
    assert gone.reads == 5 and state[2] == 0.0 and state[3] == 5
