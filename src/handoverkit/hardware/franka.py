"""Any handoverkit controller on a Franka FR3, through libfranka's 1 kHz torque loop.

:func:`run_franka` connects to a robot (or to a protocol-level simulator
such as franky-sim on loopback) with ``pylibfranka`` 0.21 (the optional extra
``franka``; it bundles libfranka 0.21, FR3 robot server protocol v10; a Panda
needs libfranka < 0.10, which does not install here), starts torque control
and, every cycle of its ``readOnce`` / ``writeOnce`` loop (pylibfranka has no
callback API):

1. builds the controller's :class:`~handoverkit.party.Observation` from the
   robot state (``q``, ``dq``, ``O_T_EE``, ``K_F_ext_hat_K`` or an external
   :class:`~handoverkit.hardware.ft.WrenchSource`) and libfranka's model
   (:func:`franka_observation`);
2. calls the same ``Party.step`` the simulation calls;
3. turns its :class:`~handoverkit.party.Command` into joint torques with the
   same impedance law (:class:`~handoverkit.control.impedance.ImpedanceController`:
   ``J^T (K x~ + D (xdot_d - xdot) + w_ff)`` plus a null-space posture
   task, with libfranka's Jacobian, mass matrix and Coriolis torques; the
   robot compensates gravity itself, so the bias is Coriolis alone);
4. checks the safety limits and writes the torques.

Frames. ``O_T_EE`` is the pose of the end-effector frame set in Desk (or
with ``set_EE``), which must be the hand's TCP, the point between the
fingertips that :class:`~handoverkit.controllers.context.ControllerContext`
describes (the Franka Hand's default EE frame is). libfranka's arrays are
column-major: ``O_T_EE[12:15]`` is the translation. The wrist wrench is
``K_F_ext_hat_K``: libfranka's estimate of the external wrench on the robot
in its stiffness frame ``K`` (``O_T_EE EE_T_K``), the same sense as the
simulation's tool-on-arm F/T reading; the controllers tare it at rest, as
they tare a real F/T sensor.

The gripper. pylibfranka's ``Gripper`` calls block (a grasp takes 0.4-1 s),
so they run in their own process, away from the 1 kHz loop's interpreter
(:class:`GripperWorker`), which is sent the latest grip command: a force
above 0 grasps with that force (inner and outer tolerance wide enough for
any object the fingers close on), 0 opens. The worker reports the width and
whether the hand holds something; the Franka Hand senses no finger force,
so the observation's finger forces are the commanded force on both fingers
while it reports a grasp and 0 otherwise (documented in the observation
below; a controller that needs real contact forces needs tactile fingers).

Safety (:class:`FrankaParams`): joint torques are limited to the FR3's
(87 N m on joints 1-4, 12 N m on 5-7) and their rate to
``max_torque_rate_Nm_s`` (900 N m/s, below libfranka's 1000 N m/s
discontinuity reflex); the loop stops cleanly (zero torque with
``motion_finished``, then ``robot.stop()``) when a joint comes within
``joint_margin_rad`` of its limit, when the TCP leaves the workspace box,
on any exception in the controller or the robot and on Ctrl-C. The gripper
is never opened by a stop: whatever it holds it keeps holding. With
``dry_run`` the controller runs on the live state but zero torque is written
(the robot holds itself by its own gravity compensation) and the gripper is
not commanded (a release would drop what it holds); the torques and grip
forces it would have commanded are recorded. ``realtime`` chooses libfranka's
``RealtimeConfig``: ``"ignore"`` where the kernel has no real-time support
(this machine), ``"enforce"`` on a lab's real-time kernel.

Recording. Every cycle goes to a :class:`~handoverkit.trial.Trial` under the
controller's role (``/<role>/ee/pose``, ``/<role>/joint/position``,
``/<role>/ft/wrench``, ``/<role>/cmd/torque``, ``/<role>/grip/...``,
``/<role>/phase``, its signals), sensed signals only: no ground truth exists
on a real robot. :attr:`FrankaRun.stats` has the loop's rate, its lost cycles
(libfranka's ``control_command_success_rate`` and cycles whose ``readOnce``
period was longer than 1 ms), the client's compute per cycle, the
command-to-state latency (:class:`CommandEcho`: from ``writeOnce`` to the
``readOnce`` whose state's ``tau_J_d`` shows the command) and why it stopped.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import importlib.util
import math
import multiprocessing as mp
import platform
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handoverkit.control.impedance import ImpedanceController, ImpedanceParams
from handoverkit.errors import ConfigError, NotAvailableError, RobotConnectionError
from handoverkit.party import Command, Observation, Party, Role, TrackedPose
from handoverkit.spatial import quat_from_matrix
from handoverkit.trial import Trial

__all__ = [
    "CALIBRATE_AT_S",
    "FR3_JOINT_MAX_RAD",
    "FR3_JOINT_MIN_RAD",
    "FR3_TORQUE_LIMITS_NM",
    "GO_AT_S",
    "JOINT_LIMITS",
    "CommandEcho",
    "FrankaParams",
    "FrankaRun",
    "GripperWorker",
    "RobotArrays",
    "RobotController",
    "SafetyStop",
    "check_safety",
    "franka_observation",
    "franky_sim_server",
    "parse_robot_url",
    "robot_arrays",
    "run_franka",
]

FR3_JOINT_MIN_RAD = (-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159)
"""FR3 joint position limits, lower, rad (Franka's FR3 datasheet)."""
FR3_JOINT_MAX_RAD = (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159)

JOINT_LIMITS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "fr3": (FR3_JOINT_MIN_RAD, FR3_JOINT_MAX_RAD),
    # Franka's Panda datasheet; also the simulated arm's (sim/panda.py), which is
    # what ``handoverkit serve`` puts behind the protocol.
    "panda": (
        (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
        (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    ),
}
"""Joint position limits by arm, ``(lower, upper)``, rad (:attr:`FrankaParams.joint_limits`)."""
"""FR3 joint position limits, upper, rad."""
FR3_TORQUE_LIMITS_NM = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
"""FR3 joint torque limits, N m."""
LIBFRANKA_TORQUE_RATE_REFLEX_NM_S = 1000.0
"""libfranka's torque discontinuity reflex, N m/s: a faster torque change stops the robot."""

URL_SCHEME = "libfranka://"

CALIBRATE_AT_S = 0.3
"""When :func:`run_franka` gives the ``"calibrate"`` cue, s: the simulation's
(:class:`~handoverkit.sim.world.TrialTiming`, ``settle_s``)."""
GO_AT_S = 0.8
"""When it gives ``"go"``, s: the simulation's (``TrialTiming.t_go_s``). A world
served by ``handoverkit serve`` starts its person at its own go, so the two
start together, as in the simulation."""


def parse_robot_url(url: str) -> str:
    """The host of ``libfranka://HOST`` (an IP address or a name).

    Raises:
        ConfigError: another scheme, or no host.
    """
    if not isinstance(url, str) or not url.startswith(URL_SCHEME):
        raise ConfigError(f"--robot: expected libfranka://HOST, got {url!r}")
    host = url[len(URL_SCHEME) :].strip("/")
    if not host or "/" in host or " " in host:
        raise ConfigError(f"--robot: expected libfranka://HOST with a host name, got {url!r}")
    return host


def _import_pylibfranka() -> Any:
    try:
        import pylibfranka
    except ImportError:
        raise NotAvailableError(
            "the libfranka backend needs pylibfranka: pip install 'handoverkit[franka]'"
        ) from None
    return pylibfranka


class SafetyStop(RuntimeError):
    """The loop stopped itself: a joint near its limit or the TCP out of its workspace."""


@dataclass(frozen=True)
class FrankaParams:
    """Settings of :func:`run_franka` (module docstring, *Safety*).

    Attributes:
        realtime: ``"ignore"`` (no real-time kernel) or ``"enforce"``.
        dry_run: run the controller on the live state, write zero torque, leave
            the gripper alone (what it would have commanded is recorded).
        max_torque_rate_Nm_s: limit on each commanded torque's rate, N m/s,
            below libfranka's 1000 N m/s reflex.
        joint_margin_rad: stop when a joint is this close to its limit, rad.
        joint_limits: whose limits those are: ``"fr3"`` (the robot libfranka
            0.21 drives) or ``"panda"`` (the simulated arm behind
            ``handoverkit serve``; :data:`JOINT_LIMITS`).
        workspace_min_m, workspace_max_m: the box the TCP must stay in, world
            (robot base) frame, m.
        impedance: the impedance law's gains (its torque limits and rate are
            set from this class).
        gripper: drive the gripper (``False``: leave it alone).
        gripper_speed_mps: finger speed of the gripper's moves, m/s.
        open_width_m: width the gripper opens to on a zero-force command, m.
    """

    realtime: str = "ignore"
    dry_run: bool = False
    max_torque_rate_Nm_s: float = 900.0  # N m/s
    joint_margin_rad: float = 0.05  # rad
    joint_limits: str = "fr3"
    workspace_min_m: tuple[float, float, float] = (0.2, -0.6, 0.05)  # m
    workspace_max_m: tuple[float, float, float] = (0.9, 0.6, 1.0)  # m
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    gripper: bool = True
    gripper_speed_mps: float = 0.1  # m/s
    open_width_m: float = 0.08  # m

    def __post_init__(self) -> None:
        if self.realtime not in ("ignore", "enforce"):
            raise ConfigError(
                f"FrankaParams.realtime: expected 'ignore' or 'enforce', got {self.realtime!r}"
            )
        if self.joint_limits not in JOINT_LIMITS:
            raise ConfigError(
                f"FrankaParams.joint_limits: expected one of {sorted(JOINT_LIMITS)}, "
                f"got {self.joint_limits!r}"
            )
        rate = self.max_torque_rate_Nm_s
        if not (isinstance(rate, int | float) and 0.0 < rate < LIBFRANKA_TORQUE_RATE_REFLEX_NM_S):
            raise ConfigError(
                "FrankaParams.max_torque_rate_Nm_s: expected a rate in (0, 1000) N m/s "
                f"(libfranka's reflex is 1000), got {rate!r}"
            )
        for name in ("joint_margin_rad", "gripper_speed_mps", "open_width_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)):
                raise ConfigError(f"FrankaParams.{name}: expected a number, got {v!r}")
            if v < 0 or (v == 0 and name != "joint_margin_rad"):
                raise ConfigError(f"FrankaParams.{name}: expected a value > 0, got {v!r}")
        lo, hi = np.asarray(self.workspace_min_m, float), np.asarray(self.workspace_max_m, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo + hi)):
            raise ConfigError("FrankaParams.workspace_*: expected three finite numbers each")
        if not np.all(lo < hi):
            raise ConfigError(
                f"FrankaParams: expected workspace_min_m < workspace_max_m, got {lo} and {hi}"
            )

    def impedance_params(self) -> ImpedanceParams:
        """The impedance law's settings with the FR3's torque limits and this rate limit."""
        return dataclasses.replace(
            self.impedance,
            torque_limits=FR3_TORQUE_LIMITS_NM,
            max_torque_rate=float(self.max_torque_rate_Nm_s),
        )


# --------------------------------------------------------------------------- the state


@dataclass(frozen=True)
class RobotArrays:
    """One robot state and its model terms as numpy arrays (base frame, SI units)."""

    q: np.ndarray  # (7,), rad
    dq: np.ndarray  # (7,), rad/s
    p_ee: np.ndarray  # (3,), m
    q_ee: np.ndarray  # (4,), (w, x, y, z)
    J: np.ndarray  # (6, 7), the EE frame's zero Jacobian
    M: np.ndarray  # (7, 7), kg m^2
    coriolis: np.ndarray  # (7,), N m
    wrench_K: np.ndarray  # (6,), K_F_ext_hat_K, N and N m
    p_K: np.ndarray  # (3,), the stiffness frame's position, m
    q_K: np.ndarray  # (4,), its orientation


def _pose(T16: Any) -> tuple[np.ndarray, np.ndarray]:
    """Position and unit quaternion of a column-major 4x4 transform (16 numbers)."""
    T = np.asarray(T16, dtype=float).reshape(4, 4, order="F")
    return T[:3, 3].copy(), quat_from_matrix(T[:3, :3], check=False)


def robot_arrays(state: Any, model: Any) -> RobotArrays:
    """The arrays of one pylibfranka ``RobotState`` and ``Model`` (lists, column-major)."""
    T = np.asarray(state.O_T_EE, dtype=float).reshape(4, 4, order="F")
    EE_T_K = np.asarray(state.EE_T_K, dtype=float).reshape(4, 4, order="F")
    T_K = T @ EE_T_K
    p, q = T[:3, 3].copy(), quat_from_matrix(T[:3, :3], check=False)
    return RobotArrays(
        q=np.asarray(state.q, dtype=float),
        dq=np.asarray(state.dq, dtype=float),
        p_ee=p,
        q_ee=q,
        J=np.asarray(model.zero_jacobian(state), dtype=float).reshape(6, 7, order="F"),
        M=np.asarray(model.mass(state), dtype=float).reshape(7, 7, order="F"),
        coriolis=np.asarray(model.coriolis(state), dtype=float),
        wrench_K=np.asarray(state.K_F_ext_hat_K, dtype=float),
        p_K=T_K[:3, 3].copy(),
        q_K=quat_from_matrix(T_K[:3, :3], check=False),
    )


def franka_observation(
    t_s: float,
    arrays: RobotArrays,
    *,
    wrench_ft: np.ndarray | None = None,
    gripper_width_m: float = float("nan"),
    grip_force_N: float = 0.0,
    grasped: bool = False,
    partner: TrackedPose | None = None,
    cues: tuple[str, ...] = (),
) -> Observation:
    """The controller's observation of one cycle (module docstring).

    Args:
        t_s: time since the loop started, s.
        arrays: the robot state (:func:`robot_arrays`).
        wrench_ft: an external F/T sensor's wrench in its frame (taken as the
            stiffness frame ``K``: mount it there, or set ``EE_T_K`` to it);
            ``None``: libfranka's ``K_F_ext_hat_K``.
        gripper_width_m: the gripper's width, m.
        grip_force_N: the grip force last commanded, N.
        grasped: whether the gripper reports that it holds something.
        partner: the partner's tracked hand, or ``None``.
        cues: cue events of this cycle.
    """
    f = grip_force_N if grasped else 0.0
    return Observation(
        t_s=float(t_s),
        p_world_ee=arrays.p_ee,
        q_world_ee=arrays.q_ee,
        twist_world_ee=arrays.J @ arrays.dq,
        wrench_ft=arrays.wrench_K.copy() if wrench_ft is None else np.asarray(wrench_ft, float),
        q_world_ft=arrays.q_K,
        p_world_ft=arrays.p_K,
        gripper_width_m=float(gripper_width_m),
        finger_normal_N=np.array([f, f]),
        partner=partner,
        cues=cues,
    )


def check_safety(arrays: RobotArrays, params: FrankaParams) -> None:
    """Raise :class:`SafetyStop` when a joint is near its limit or the TCP is out of its box."""
    m = params.joint_margin_rad
    q_min, q_max = JOINT_LIMITS[params.joint_limits]
    lo, hi = np.asarray(q_min) + m, np.asarray(q_max) - m
    bad = np.flatnonzero((arrays.q < lo) | (arrays.q > hi))
    if bad.size:
        j = int(bad[0])
        raise SafetyStop(
            f"joint {j + 1} at {arrays.q[j]:.4f} rad, within {m} rad of its limits "
            f"[{q_min[j]}, {q_max[j]}]"
        )
    p = arrays.p_ee
    if np.any(p < np.asarray(params.workspace_min_m)) or np.any(
        p > np.asarray(params.workspace_max_m)
    ):
        raise SafetyStop(
            f"TCP at {np.round(p, 4).tolist()} m left the workspace box "
            f"{list(params.workspace_min_m)} .. {list(params.workspace_max_m)}"
        )


# --------------------------------------------------------------------------- the controller


class RobotController:
    """A named handoverkit controller whose context is the robot's start (a :class:`Party`).

    In the simulation the scene gives a controller its
    :class:`~handoverkit.controllers.context.ControllerContext` before the
    trial; on a robot the start pose is only known once the first state
    arrives, so the controller is made in :meth:`reset`: the TCP's pose then
    is its start and retract pose, the object and hand are named here.

    Args:
        name: a controller of :data:`handoverkit.controllers.CONTROLLERS` (``threshold``,
            ``fluid``, ``haptic-fsm``...).
        role: giver (``r2h``) or receiver (``h2r``).
        object_name: the object handed over (its mass and grasp points).
        hand_name: the robot hand (``franka``: the Franka Hand).
        params: the controller's parameter overrides.
    """

    def __init__(
        self,
        name: str,
        role: Role,
        object_name: str = "bottle",
        hand_name: str = "franka",
        params: dict[str, Any] | None = None,
    ) -> None:
        from handoverkit.controllers import CONTROLLERS
        from handoverkit.hands import get_hand
        from handoverkit.objects import get_object

        if name not in CONTROLLERS:
            raise ConfigError(
                f"--controller: unknown controller {name!r}; known: {sorted(CONTROLLERS)}"
            )
        self.name, self.role = name, role
        self.object, self.hand = get_object(object_name), get_hand(hand_name)
        self.params = dict(params or {})
        self.controller: Party | None = None

    def reset(self, obs: Observation) -> None:
        from handoverkit.controllers import make_controller
        from handoverkit.controllers.context import ControllerContext

        context = ControllerContext(
            role=self.role,
            object=self.object,
            hand=self.hand,
            dt_s=0.001,
            start_pos=obs.p_world_ee.copy(),
            start_quat=obs.q_world_ee.copy(),
            retract_pos=obs.p_world_ee.copy(),
        )
        self.controller = make_controller(self.name, context, self.params)
        self.controller.reset(obs)

    def step(self, obs: Observation) -> Command:
        if self.controller is None:
            raise RuntimeError("RobotController.step before reset")
        return self.controller.step(obs)


# --------------------------------------------------------------------------- loopback


@contextlib.contextmanager
def franky_sim_server(host: str = "127.0.0.1", timeout_s: float = 60.0) -> Iterator[str]:
    """franky-sim's MuJoCo FR3 serving libfranka's protocol on ``host``, in a subprocess.

    TCP 1337 (robot) and 1338 (gripper), the 1 kHz state over UDP; it
    compensates gravity as a real FR3 does, never reports external forces
    or errors, and runs below real time on a small machine. Yields the host
    once the robot's and the gripper's ports answer; stops the server on exit.

    Raises:
        NotAvailableError: franky-sim is not installed.
        ConnectionError: the server did not start within ``timeout_s``.
    """
    if importlib.util.find_spec("franky_sim") is None:
        raise NotAvailableError("the loopback robot needs franky-sim: pip install franky-sim")
    code = (
        "import sys; sys.argv = ['franky-sim', '--simulator', 'mujoco', '--hostname', "
        f"{host!r}]; from franky_sim.run_server import main; main()"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:  # the robot's port and the gripper's: both must answer
                socket.create_connection((host, 1337), timeout=0.2).close()
                socket.create_connection((host, 1338), timeout=0.2).close()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise ConnectionError(
                        f"franky-sim did not start on {host} within {timeout_s} s"
                    ) from None
                time.sleep(0.1)
        yield host
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


# --------------------------------------------------------------------------- the gripper


_GRIPPER_TRIES = 3  # a failed gripper command is tried this often before it is given up
_GRIPPER_READ_FAILURES = 5  # consecutive failed state reads that end the gripper process


def _gripper_main(host: str, commands: Any, state: Any, speed: float, open_w: float) -> None:
    """The gripper process: executes the latest command, publishes width, grasp and health.

    ``state`` is ``[width, grasped, ok, failures]``: ``ok`` is 1 while the last
    state read and the last command succeeded; ``failures`` counts the failed
    reads and command tries. A failed command is tried again (a command is
    sent once: the parent sends only changes); a newer command replaces it.
    """
    import queue

    pf = _import_pylibfranka()
    gripper = pf.Gripper(host)
    last: float | None = None  # the last command carried out
    pending: float | None = None  # a command to carry out, and its tries left
    tries = 0
    read_failures = 0
    while True:
        try:
            s = gripper.read_once()
        except RuntimeError:  # a timeout, or the gripper gone (libfranka's NetworkException)
            state[2], state[3] = 0.0, state[3] + 1.0
            read_failures += 1
            if read_failures >= _GRIPPER_READ_FAILURES:
                return
            continue
        read_failures = 0
        state[0], state[1] = float(s.width), 1.0 if s.is_grasped else 0.0
        if pending is None:
            state[2] = 1.0
        try:
            cmd = commands.get(timeout=0.02)
            while True:  # only the newest counts
                try:
                    cmd = commands.get_nowait()
                except queue.Empty:
                    break
        except queue.Empty:
            cmd = False  # nothing new
        if cmd is None:
            return
        if cmd is not False:
            force = float(cmd)
            if last is None or (force > 0.0) != (last > 0.0) or abs(force - last) >= 1.0:
                pending, tries = force, _GRIPPER_TRIES
        if pending is None:
            continue
        try:
            if pending > 0.0:
                gripper.grasp(0.0, speed, pending, 0.1, 0.1)
            else:
                gripper.move(open_w, speed)
        except RuntimeError:
            state[2], state[3] = 0.0, state[3] + 1.0
            tries -= 1
            if tries <= 0:
                last, pending = pending, None  # given up: reported by the failures
        else:
            last, pending = pending, None
            state[2] = 1.0


class GripperWorker:
    """pylibfranka's gripper in its own process (module docstring, *The gripper*).

    Args:
        host: the robot's address.
        speed_mps: finger speed, m/s.
        open_width_m: width a zero-force command opens to, m.
        connect_timeout_s: how long to wait for the gripper to answer, s.

    Raises:
        RobotConnectionError: the gripper did not answer in time.
    """

    def __init__(
        self,
        host: str,
        speed_mps: float = 0.1,
        open_width_m: float = 0.08,
        connect_timeout_s: float = 30.0,
    ) -> None:
        ctx = mp.get_context("spawn")
        self._commands = ctx.Queue()
        self._state = ctx.Array("d", [float("nan"), 0.0, 0.0, 0.0])
        self._proc = ctx.Process(
            target=_gripper_main,
            args=(host, self._commands, self._state, speed_mps, open_width_m),
            daemon=True,
        )
        self._proc.start()
        self.force_N = 0.0
        self._sent: float | None = None
        deadline = time.monotonic() + connect_timeout_s  # connected before the loop starts
        while not self._state[2] > 0.5:
            if not self._proc.is_alive() or time.monotonic() > deadline:
                self.close()
                raise RobotConnectionError(
                    f"the gripper at {host} did not answer within {connect_timeout_s} s"
                )
            time.sleep(0.01)

    def command(self, force_N: float) -> None:
        """Ask for a grip force (0: open); repeated equal commands are not sent again."""
        f = max(float(force_N), 0.0) if math.isfinite(force_N) else self.force_N
        self.force_N = f
        if self._sent is None or (f > 0.0) != (self._sent > 0.0) or abs(f - self._sent) >= 1.0:
            self._commands.put(f)
            self._sent = f

    @property
    def width_m(self) -> float:
        """The last width the gripper reported, m (NaN before the first)."""
        return float(self._state[0])

    @property
    def grasped(self) -> bool:
        """Whether the gripper reports that it holds something."""
        return self._state[1] > 0.5

    @property
    def ok(self) -> bool:
        """Whether the gripper is connected and its last command did not fail."""
        return self._state[2] > 0.5 and self._proc.is_alive()

    @property
    def failures(self) -> int:
        """Failed state reads and command tries so far."""
        return int(self._state[3])

    def close(self) -> None:
        """Stop the process (the fingers stay where they are: whatever is held stays held)."""
        self._commands.put(None)
        self._proc.join(timeout=3.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=2.0)


# --------------------------------------------------------------------------- the loop


class CommandEcho:
    """Command-to-state latency: when a written torque first shows in the robot's state.

    A robot state's ``tau_J_d`` is the torque command the robot last applied,
    sent back in single precision (franky-sim's, at least: within 1e-8 of
    what was written). :meth:`sent` notes each command written (its torques,
    cycle and wall time); :meth:`read` looks for it in each state read, newest
    first, within :attr:`tol_Nm`: the first state that shows a command gives
    its latency, from the write to the read that returns it, in wall seconds
    and in cycles. Older commands not seen by then were overtaken (the robot
    applied a newer one) and are dropped. A command within ``tol_Nm`` of the
    one before it cannot be told from it: it is not measured.

    Args:
        depth: how many commands wait for their echo at most.
        tol_Nm: how close an echo must be, N m (single precision on 87 N m: 5e-6).
    """

    def __init__(self, depth: int = 32, tol_Nm: float = 1e-5) -> None:
        self._sent: collections.deque[tuple[np.ndarray, int, float, bool]] = collections.deque(
            maxlen=depth
        )
        self.tol_Nm = float(tol_Nm)
        self._last: np.ndarray | None = None
        self.wall_s: list[float] = []
        self.cycles: list[int] = []

    def sent(self, tau: Any, cycle: int, t_wall_s: float) -> None:
        """A command was written at ``cycle``, at wall time ``t_wall_s``."""
        tau = np.asarray(tau, dtype=float)
        last = self._last
        distinct = last is None or float(np.max(np.abs(tau - last))) > self.tol_Nm
        self._sent.append((tau, cycle, t_wall_s, distinct))
        self._last = tau

    def read(self, tau_J_d: Any, cycle: int, t_wall_s: float) -> None:
        """A state was read at ``cycle``, at wall time ``t_wall_s``; ``tau_J_d`` its echo."""
        sent = self._sent
        if not sent:
            return
        seen = np.asarray(tau_J_d, dtype=float)
        for i in range(len(sent) - 1, -1, -1):
            tau, k, t_w, distinct = sent[i]
            if float(np.max(np.abs(tau - seen))) <= self.tol_Nm:
                if distinct:
                    self.wall_s.append(t_wall_s - t_w)
                    self.cycles.append(cycle - k)
                for _ in range(i + 1):
                    sent.popleft()
                return


@dataclass
class FrankaRun:
    """What :func:`run_franka` returns: the recording and the loop's statistics."""

    trial: Trial
    stats: dict[str, Any]


def run_franka(
    party: Party,
    host: str,
    *,
    params: FrankaParams | None = None,
    duration_s: float = 10.0,
    go_at_s: float | None = GO_AT_S,
    calibrate_at_s: float | None = CALIBRATE_AT_S,
    wrench_source: Any | None = None,
    partner_source: Callable[[float], TrackedPose | None] | None = None,
    stop_when: Callable[[Command], bool] | None = None,
) -> FrankaRun:
    """Run ``party`` on the robot at ``host`` for ``duration_s`` (module docstring).

    Args:
        party: the controller (any :class:`~handoverkit.party.Party`).
        host: the robot's (or simulator's) address.
        params: settings; ``None``: :class:`FrankaParams` defaults.
        duration_s: longest run, s of robot time.
        go_at_s: when the ``"go"`` cue is given, s (:data:`GO_AT_S`); ``None``: never.
        calibrate_at_s: when the ``"calibrate"`` cue is given, s
            (:data:`CALIBRATE_AT_S`; the robot holds still from then to
            ``"go"`` while a controller tares its wrist sensor, seed 000 VI-2,
            as in the simulation's 0.5 s calibration); ``None``: never (a
            controller that needs it then never estimates its load share).
        wrench_source: an external F/T sensor
            (:class:`~handoverkit.hardware.ft.WrenchSource`); ``None``:
            libfranka's estimate.
        partner_source: the partner's tracked hand at a time, or ``None``.
        stop_when: ends the run early when it returns true for a command.

    Returns:
        The :class:`FrankaRun`; ``stats["stopped_by"]`` is ``"duration"``,
        ``"controller"`` (``stop_when``), ``"safety: ..."``, ``"exception: ..."``
        or ``"interrupt"``.

    Raises:
        NotAvailableError: pylibfranka is not installed.
        ConfigError: bad settings.
        NotAvailableError: ``realtime="enforce"`` on a kernel without real-time support.
        RobotConnectionError: no robot (or gripper) answered at ``host``.
    """
    pf = _import_pylibfranka()
    params = params or FrankaParams()
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"run_franka.duration_s: expected > 0 s, got {duration_s!r}")
    realtime = (
        pf.RealtimeConfig.kIgnore if params.realtime == "ignore" else (pf.RealtimeConfig.kEnforce)
    )
    if params.realtime == "enforce" and not _realtime_kernel():
        # Checked before connecting: libfranka connects first, then refuses.
        raise NotAvailableError(
            "realtime='enforce': this kernel has no real-time support (no PREEMPT_RT, no "
            "/sys/kernel/realtime); a robot's control PC needs one; realtime='ignore' "
            "(--realtime ignore) only where none is, for loopback tests"
        )
    try:
        robot = pf.Robot(host, realtime)
    except pf.RealtimeException as exc:
        raise NotAvailableError(
            f"{exc} (realtime='enforce'): run on a real-time kernel, as a robot's control PC "
            "must; realtime='ignore' (--realtime ignore) only where none is, for loopback tests"
        ) from None
    except pf.NetworkException as exc:
        raise RobotConnectionError(f"no robot answered at {host}: {exc}") from None
    model = robot.load_model()
    gripper = (
        GripperWorker(host, params.gripper_speed_mps, params.open_width_m)
        if params.gripper
        else None
    )
    impedance = ImpedanceController(params.impedance_params(), 0.001)
    role = getattr(party, "role", None)
    prefix = f"/{getattr(role, 'value', 'robot')}"
    trial = Trial(meta={"backend": "libfranka", "host": host, "dry_run": params.dry_run})
    stats: dict[str, Any] = {"cycles": 0, "late_cycles": 0, "stopped_by": "duration"}
    zero = pf.Torques([0.0] * 7)
    try:
        # The party is made on the state before torque control starts: its reset
        # (a controller's construction) may take longer than a 1 ms cycle.
        arrays = robot_arrays(robot.read_once(), model)
        party.reset(franka_observation(0.0, arrays, gripper_width_m=_width(gripper)))
    except BaseException:
        if gripper is not None:
            gripper.close()
        raise
    impedance.reset(q_joints=arrays.q, tau_prev=np.zeros(7))
    control = robot.start_torque_control()
    t = 0.0
    t_wall0 = time.perf_counter()
    success_min = 1.0
    wrench: np.ndarray | None = None
    compute_s: list[float] = []
    echo = CommandEcho()
    try:
        go_sent, cal_sent, phase = False, False, None
        first = True
        while True:
            state, period = control.readOnce()
            t_read = time.perf_counter()
            # libfranka's period counts the robot's states since the last read
            # (its time is the state's message id, ms); the first cycle is t = 0.
            dt = 0.0 if first else float(period.to_sec())
            first = False
            t += dt
            cycle = stats["cycles"]
            stats["cycles"] += 1
            stats["late_cycles"] += max(round(dt * 1000.0) - 1, 0)
            echo.read(state.tau_J_d, cycle, t_read)
            success_min = min(success_min, float(state.control_command_success_rate))
            arrays = robot_arrays(state, model)
            check_safety(arrays, params)
            if wrench_source is not None:
                sample = wrench_source.read()
                if sample is not None:
                    wrench = sample.wrench
            cues: tuple[str, ...] = ()
            if calibrate_at_s is not None and not cal_sent and t >= calibrate_at_s:
                cues, cal_sent = ("calibrate",), True
            if go_at_s is not None and not go_sent and t >= go_at_s:
                cues, go_sent = (*cues, "go"), True
            obs = franka_observation(
                t,
                arrays,
                wrench_ft=wrench,
                gripper_width_m=_width(gripper),
                grip_force_N=0.0 if gripper is None else gripper.force_N,
                grasped=gripper is not None and gripper.grasped,
                partner=None if partner_source is None else partner_source(t),
                cues=cues,
            )
            cmd = party.step(obs)
            tau = impedance.torque(
                arrays.J, obs.twist_world_ee, arrays.p_ee, arrays.q_ee, cmd, arrays.coriolis,
                M=arrays.M, q_joints=arrays.q, dq=arrays.dq,
            )  # fmt: skip
            done = t >= duration_s or (stop_when is not None and stop_when(cmd))
            tau_out = tau.tolist()
            out = zero if params.dry_run else pf.Torques(tau_out)
            if done:
                stats["stopped_by"] = "duration" if t >= duration_s else "controller"
                out = zero
                out.motion_finished = True
            t_write = time.perf_counter()
            compute_s.append(t_write - t_read)
            control.writeOnce(out)
            if not (done or params.dry_run):  # a dry run's zeros all look alike
                echo.sent(tau_out, cycle, t_write)
            if gripper is not None and not params.dry_run:  # a dry run's release would drop it
                gripper.command(cmd.grip_force_N)
            _record(trial, prefix, t, obs, arrays, cmd, tau, gripper)
            if cmd.phase != phase:  # text topics on change
                phase = cmd.phase
                trial.add(f"{prefix}/phase", t, phase)
            if done:
                break
    except SafetyStop as exc:
        stats["stopped_by"] = f"safety: {exc}"
        _finish(control, pf)
    except KeyboardInterrupt:
        stats["stopped_by"] = "interrupt"
        _finish(control, pf)
    except Exception as exc:  # the controller's or the robot's: stop cleanly, then report
        stats["stopped_by"] = f"exception: {type(exc).__name__}: {exc}"
        _finish(control, pf)
    finally:
        wall = time.perf_counter() - t_wall0
        try:
            robot.stop()
        except RuntimeError:
            pass
        if gripper is not None:
            gripper.close()
    stats["robot_time_s"] = t
    stats["wall_time_s"] = wall
    stats["loop_rate_hz"] = stats["cycles"] / wall if wall > 0 else float("nan")
    stats["control_command_success_rate_min"] = success_min
    if gripper is not None:
        stats["gripper_failures"] = gripper.failures
    if compute_s:  # from readOnce's return to writeOnce: the client's share of the 1 ms
        c = np.asarray(compute_s) * 1e6
        stats["cycle_compute_us_median"] = float(np.median(c))
        stats["cycle_compute_us_p99"] = float(np.percentile(c, 99))
        stats["deadline_misses"] = int(np.count_nonzero(c > 1000.0))
    if echo.cycles:  # from writeOnce to the readOnce whose state shows the command
        stats["command_to_state_us_median"] = float(np.median(echo.wall_s) * 1e6)
        stats["command_to_state_us_p99"] = float(np.percentile(echo.wall_s, 99) * 1e6)
        stats["command_to_state_cycles_median"] = float(np.median(echo.cycles))
        stats["commands_echoed"] = len(echo.cycles)
    trial.meta["stats"] = stats
    return FrankaRun(trial=trial, stats=stats)


def _realtime_kernel() -> bool:
    """Whether this kernel is a real-time one (as libfranka judges it)."""
    try:
        with open("/sys/kernel/realtime") as fh:
            if fh.read().strip() == "1":
                return True
    except OSError:
        pass
    return "PREEMPT_RT" in platform.uname().version


def _width(gripper: GripperWorker | None) -> float:
    return float("nan") if gripper is None else gripper.width_m


def _finish(control: Any, pf: Any) -> None:
    """End the motion with zero torque (libfranka then holds the robot in its own control)."""
    out = pf.Torques([0.0] * 7)
    out.motion_finished = True
    try:
        control.writeOnce(out)
    except RuntimeError:
        pass  # the connection is gone: libfranka has stopped the robot already


def _record(
    trial: Trial,
    prefix: str,
    t: float,
    obs: Observation,
    arrays: RobotArrays,
    cmd: Command,
    tau: np.ndarray,
    gripper: GripperWorker | None,
) -> None:
    trial.add(f"{prefix}/ee/pose", t, np.concatenate((arrays.p_ee, arrays.q_ee)))
    trial.add(f"{prefix}/joint/position", t, arrays.q)
    trial.add(f"{prefix}/ft/wrench", t, obs.wrench_ft)
    trial.add(f"{prefix}/cmd/torque", t, tau)
    trial.add(f"{prefix}/cmd/pose", t, np.concatenate((cmd.p_world_target, cmd.q_world_target)))
    trial.add(f"{prefix}/grip/force_cmd", t, float(cmd.grip_force_N))
    if gripper is not None:
        trial.add(f"{prefix}/grip/width", t, gripper.width_m)
    for name, value in (cmd.signals or {}).items():
        trial.add(f"{prefix}/signal/{name}", t, float(value))
