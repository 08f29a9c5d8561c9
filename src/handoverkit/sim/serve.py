"""handoverkit's own handover world behind the libfranka protocol (``handoverkit serve``).

``handoverkit serve r2h`` runs the usual simulated trial (the MuJoCo world, the
simulated person, every sensor with its rate, noise and latency) with the
robot's decisions coming from a libfranka client, any program that drives a
Franka FR3 (``handoverkit run r2h --robot libfranka://HOST``, or a lab's own;
:func:`handoverkit.runner.serve_world` runs it):
the controller sits on the far side of the real protocol, and the trial is
recorded and scored as any other.

The protocol is franky-sim's (``franky_sim``, MuJoCo 4, Apache-2.0): its
:class:`~franky_sim.franka_robot_server.FrankaRobotServer` speaks libfranka's
TCP/UDP protocol (robot on port 1337, gripper on 1338). Here its robot is a
:func:`make_server`'s robot, a franky-sim robot whose joints are the handoverkit
world's arm; franky-sim's own simulator is not used.

**Lockstep.** The world steps at 1 ms and the robot's party is a
:class:`RemoteController`: each tick it sends the client the robot state of
that tick and waits for the client's torque command answering it (the
command names the message id of the state it answers; a late answer to an
earlier state does not count), so a slow client slows the simulation instead
of losing commands (the simulated clock,
not the wall clock, is what both sides see; ``control_command_success_rate``
is 1). The torques go to the arm plus its own gravity compensation
(:attr:`~handoverkit.party.Command.joint_torque`), as on a Franka.

**What the client gets**, all from the robot's own sensing: ``q``, ``dq`` and
the measured torques of the world's arm; ``O_T_EE`` from the FR3 model the
client also uses (the same kinematics as the world's arm, tested) with the
served hand's TCP; ``K_F_ext_hat_K`` / ``O_F_ext_hat_K`` from the simulated
wrist F/T sensor (its noise, bias and latency), less the hand's own weight,
in the stiffness frame ``K`` (the EE frame) and the base frame; the gripper's
width. The partner's tracked hand (the robot's simulated tracker: 120 Hz,
10 ms, noise) goes out as the UDP pose datagram of
:mod:`handoverkit.hardware.tracker`, in the robot's base frame, to
``tracker_to`` (the client's ``--tracker``).

**Start and end.** The world waits at its first tick until a client has
connected and started torque control; the hand starts closed on the object
(r2h) with ``hold_grip_N`` until the client commands its gripper. When the
trial ends (the world's usual end: handover complete, a drop, the timeout)
the robot is frozen and the server keeps answering until the client finishes
its motion (``motion_finished``) or ``linger_s`` passes, so the client ends
cleanly; then the trial is written.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from handoverkit.errors import NotAvailableError
from handoverkit.hands import HandParams
from handoverkit.party import Command, Observation, Role
from handoverkit.sim.bodies import RobotBody
from handoverkit.spatial import matrix_from_quat, quat_from_matrix

__all__ = ["RemoteController", "make_server"]

# Without an answer for this long (wall clock), the state goes again (a lost
# datagram). Rarely: libfranka's time is the state's message id, so each state
# re-sent is a millisecond more on the client's clock than in the world.
_RESEND_S = 0.2
_MESSAGE_ID = struct.Struct("<Q")  # a libfranka command opens with the id of the state it answers


def _import_franky() -> Any:
    try:
        import franky_sim
    except ImportError:
        raise NotAvailableError(
            "handoverkit serve needs franky-sim (its libfranka protocol server): "
            "pip install franky-sim"
        ) from None
    return franky_sim


def make_server(body: RobotBody, hand: HandParams, base_pos: Any, base_quat: Any, host: str) -> Any:
    """A franky-sim robot server on ``host`` whose robot is ``body``.

    The robot is a franky-sim ``BaseRobot`` over the world's arm: its joints
    are the arm's, the torques it is sent go to the arm (plus gravity, by the
    world), its external wrench is the wrist sensor's (``sense``).

    Returns:
        ``(server, robot)``: the bound ``FrankaRobotServer`` (``init()`` done)
        and its robot.
    """
    _import_franky()
    from franky_sim.franka_robot_server import FrankaRobotServer

    robot = _served_robot_class()(body, hand, base_pos, base_quat)

    class _Server(FrankaRobotServer):
        """Notes the state each UDP command answers, so the lockstep knows the client has."""

        answered_id = -1  # the message id of the state the newest command answers

        def _handle_udp_command(self, command_data: bytes) -> None:
            super()._handle_udp_command(command_data)
            self.answered_id = int(_MESSAGE_ID.unpack_from(command_data)[0])

        @property
        def next_state_id(self) -> int:
            """The message id the next state sent will carry (franky-sim counts from 0)."""
            return int(self._FrankaServer__message_id)

    server = _Server(robot, [host])
    server.init()
    return server, robot


_SERVED: type | None = None


def _served_robot_class() -> type:
    """:class:`ServedRobot`, defined on first use (its base class is franky-sim's)."""
    global _SERVED
    if _SERVED is not None:
        return _SERVED
    _import_franky()
    from franky_sim.base_simulator import BaseRobot, InnerRobotState, RobotParameters
    from franky_sim.constants import FRANKA_TORQUE_LIMITS_HIGH, FRANKA_TORQUE_LIMITS_LOW

    class _ServedRobot(BaseRobot):
        def __init__(self, body: RobotBody, hand: HandParams, base_pos: Any, base_quat: Any):
            params = RobotParameters(
                ee_mass=float(hand.mass_kg),
                ee_com=tuple(float(v) for v in hand.com_m),
                ee_tcp_xyz=(0.0, 0.0, float(hand.tcp_z_m)),
                ee_tcp_rpy=(0.0, 0.0, float(hand.yaw_rad)),
            )
            super().__init__(robot_parameters=params, has_gripper=True)
            self.body = body
            self.hand_params = hand
            self.R_world_base = matrix_from_quat(np.asarray(base_quat, dtype=float))
            self.p_world_base = np.asarray(base_pos, dtype=float)
            self.tau_cmd = np.zeros(7)
            self.grip_force_N = 0.0
            self.wrench_O = np.zeros(6)  # the external wrench on the EE, base frame
            self.wrench_K = np.zeros(6)  # ... in the stiffness frame

        # -- what franky-sim's server calls

        def _get_state(self) -> Any:
            arm = self.body.arm
            return InnerRobotState(
                q=tuple(arm.q().tolist()),
                dq=tuple(arm.dq().tolist()),
                tau_j=tuple(self.body.tau.tolist()),
            )

        def torque_control(self, torques: Any, has_new_command: bool = True) -> None:
            tau = np.clip(
                np.asarray(torques, dtype=float),
                FRANKA_TORQUE_LIMITS_LOW,
                FRANKA_TORQUE_LIMITS_HIGH,
            )
            t = self._BaseRobot__t  # franky-sim's own step time
            self._tracked_state_components["tau_J_d"].set(t, tau, call_observers=has_new_command)
            self.tau_cmd = tau  # the world adds the arm's gravity (Command.joint_torque)

        def _torque_control(self, torques: Any) -> None:  # pragma: no cover - not reached
            self.tau_cmd = np.asarray(torques, dtype=float)

        def set_hand_goal(self, width: float, max_velocity: float, max_force: float) -> None:
            # A grasp or a move to a smaller width closes with the force asked; a
            # wider one opens (the gripper law opens fully on zero force).
            closing = float(width) < self._get_hand_width() - 1e-3
            self.grip_force_N = float(max_force) if closing else 0.0

        def _get_hand_width(self) -> float:
            return float(self.body.arm.width())

        @property
        def state(self) -> Any:
            s = super().state
            return s.replace(
                O_F_ext_hat_K=tuple(self.wrench_O.tolist()),
                K_F_ext_hat_K=tuple(self.wrench_K.tolist()),
            )

        # -- what the world's remote party calls

        def sense(self, obs: Observation) -> None:
            """The wrist F/T sample of this tick as libfranka's external-wrench estimate."""
            w = obs.wrench_ft
            if w is None or obs.q_world_ft is None or obs.p_world_ft is None:
                return
            if not np.all(np.isfinite(w)):
                return  # a bad sample: keep the last estimate
            R_ft = matrix_from_quat(obs.q_world_ft)
            f_w, t_w = R_ft @ w[:3], R_ft @ w[3:]
            # Less the hand's own weight (a Franka's configured end-effector load).
            h = self.hand_params
            R_ee = matrix_from_quat(obs.q_world_ee)
            g = np.array([0.0, 0.0, -9.81])
            p_com = obs.p_world_ee + R_ee @ (np.asarray(h.com_m) - np.array([0, 0, h.tcp_z_m]))
            f_w = f_w - h.mass_kg * g
            t_w = t_w - np.cross(p_com - obs.p_world_ft, h.mass_kg * g)
            # Referred to the TCP (K = EE: EE_T_K is the identity).
            t_w = t_w - np.cross(obs.p_world_ee - obs.p_world_ft, f_w)
            Rb = self.R_world_base
            self.wrench_O = np.concatenate((Rb.T @ f_w, Rb.T @ t_w))
            self.wrench_K = np.concatenate((R_ee.T @ f_w, R_ee.T @ t_w))

        def tick(self) -> None:
            """franky-sim's end of a step: its tracked state finalised, its clock on 1 ms."""
            self._post_step()

        def base_pose_of(self, p_world: np.ndarray, q_world: np.ndarray) -> tuple[Any, Any]:
            """A world pose in the robot's base frame."""
            Rb = self.R_world_base
            p = Rb.T @ (np.asarray(p_world, dtype=float) - self.p_world_base)
            q = quat_from_matrix(Rb.T @ matrix_from_quat(q_world))
            return p, q

    _SERVED = _ServedRobot
    return _SERVED


class RemoteController:
    """The robot's party in a served world: its commands come from a libfranka client.

    Args:
        role: the robot's role (giver in r2h, receiver in h2r).
        server: the franky-sim server (:func:`make_server`).
        robot: its served robot.
        hold_grip_N: the grip the hand keeps until the client commands the
            gripper, N (it starts closed on the object in r2h).
        connect_timeout_s: how long the first tick waits for a client to start
            torque control, s (wall clock).
        answer_timeout_s: how long a tick waits for the client's command, s.
        tracker_send: sends the tracked partner's hand (``(p, q)`` in the base
            frame) to the client; ``None``: no tracker stream.
        clock: the wall clock.
    """

    name = "libfranka-client"

    def __init__(
        self,
        role: Role,
        server: Any = None,
        robot: Any = None,
        *,
        hold_grip_N: float = 20.0,
        connect_timeout_s: float = 120.0,
        answer_timeout_s: float = 20.0,
        tracker_send: Callable[[np.ndarray, np.ndarray], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.role = role
        self.server = server
        self.robot = robot
        self.hold_grip_N = float(hold_grip_N)
        self.connect_timeout_s = float(connect_timeout_s)
        self.answer_timeout_s = float(answer_timeout_s)
        self._send_pose = tracker_send
        self._clock = clock
        self._partner_stamp = -math.inf
        self.client_ticks = 0
        self.client_finished = False

    def attach(self, server: Any, robot: Any) -> None:
        """The server and robot, once the world (and so the arm) exists."""
        self.server, self.robot = server, robot

    def _torque_mode(self) -> bool:
        from franky_sim.franka_robot_protocol import StateControllerMode

        mode = self.server.robot_state.controller_mode
        return bool(mode == StateControllerMode.kExternalController)

    def _idle_once(self) -> None:
        self.server.process_commands()
        self.robot.tick()
        self.server.send_state()

    def reset(self, obs: Observation) -> None:
        """Wait (wall clock) for a client to connect and start torque control."""
        self.robot.grip_force_N = self.hold_grip_N if self.role is Role.GIVER else 0.0
        self.robot.sense(obs)
        deadline = self._clock() + self.connect_timeout_s
        # franky-sim's order: commands (they set the step's desired torque), its
        # step, then the state; its state exists from its first step on.
        while True:
            self.server.process_commands()
            self.robot.tick()
            if self._torque_mode():
                self.server.process_commands()  # the desired torque of the next step
                # libfranka's start of torque control waits for one state in the
                # new mode; its first readOnce then reads the first tick's.
                self.server.send_state()
                return
            if self._clock() > deadline:
                raise TimeoutError(
                    f"serve: no libfranka client started torque control within "
                    f"{self.connect_timeout_s:g} s"
                )
            self.server.send_state()
            time.sleep(0.001)

    def step(self, obs: Observation) -> Command:
        """Send this tick's state, wait for the client's torques, command them."""
        robot, server = self.robot, self.server
        robot.sense(obs)
        partner = obs.partner
        if self._send_pose is not None and partner is not None:
            if partner.stamp_s > self._partner_stamp:
                self._partner_stamp = partner.stamp_s
                self._send_pose(*robot.base_pose_of(partner.p_world, partner.q_world))
        robot.tick()
        first_id = server.next_state_id  # this tick's states carry this id and the later ones
        server.send_state()
        if not self.client_finished:
            now = self._clock()
            deadline, resend = now + self.answer_timeout_s, now + _RESEND_S
            # A late answer to an earlier tick's re-sent state does not count: the
            # torque applied is always the client's answer to this tick's state.
            while True:
                server.process_commands()
                if server.answered_id >= first_id:
                    self.client_ticks += 1  # its command is applied (torque_control)
                    break
                if not self._torque_mode():
                    self.client_finished = True  # motion finished: the robot holds
                    break
                now = self._clock()
                if now > resend:
                    # No answer for long: a lost datagram. The same instant again,
                    # no world time passed (but a millisecond of the client's clock).
                    server.send_state()
                    resend = now + _RESEND_S
                if now > deadline:
                    raise TimeoutError(
                        f"serve: the client sent no command for {self.answer_timeout_s:g} s"
                    )
        else:
            server.process_commands()  # idle: franky-sim's joint hold
        return Command(
            p_world_target=obs.p_world_ee,
            q_world_target=obs.q_world_ee,
            joint_torque=robot.tau_cmd.copy(),
            grip_force_N=robot.grip_force_N,
            phase="client" if not self.client_finished else "client_done",
        )

    def linger(self, seconds: float) -> None:
        """After the trial: keep answering a frozen robot until the client ends its motion."""
        deadline = self._clock() + float(seconds)
        while self._torque_mode() and self._clock() < deadline:
            self._idle_once()
            time.sleep(0.0005)
