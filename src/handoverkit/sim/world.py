"""The world loop: 1 ms physics, sensors at their rates, one Party per body.

``World(scene, parties)`` runs any pairing: a mapping from body name to the
:class:`~handoverkit.party.Party` that drives it (a robot controller, a
simulated human), one giver and one receiver. Each tick (DESIGN.md,
"Layers"):

1. contacts of the last step are classified (ground truth, for scoring and
   for the simulated pads and fingertips);
2. every body's sensors are offered the true values and deliver what is due
   after their latency;
3. each party whose period is due gets the
   :class:`~handoverkit.party.Observation` its body built from *delivered*
   samples only and returns a :class:`~handoverkit.party.Command` (a party
   decides every tick unless it has a ``period_s``: the simulated person
   decides at 200 Hz);
4. every body applies its party's latest command: a robot through the
   Cartesian impedance law and the gripper law into joint torques and finger
   forces, a person through its compliant arm into forces on its hand;
5. every signal is recorded, keyed by role (``/giver/...``,
   ``/receiver/...``; ``meta["parties"]`` says which body and kind plays
   each role); physics advances one step.

The trial ends when the receiver has held the object alone for
``hold_after_s``, when the object touches anything but the hands (a drop;
recorded for a short while longer), or at ``timeout_s``.

With a shelf (:class:`~handoverkit.sim.scene.ShelfSpec`, seed 004 IV):

* touching the shelf is not a drop: a drop is the object touching anything
  but the hands and the shelf, or its CoM falling below 0.2 m; the receiver
  "holds alone" only off the shelf;
* with ``object_start="shelf"`` (r2h) the object starts on the shelf and
  the giver robot picks it up from there: the receiver holding it alone
  counts only once the giver has held it off the shelf (a receiver that
  takes it from the shelf itself has been handed nothing);
* when the receiver is a robot (h2r) it then places the object on the
  shelf: the handover completing (the receiver alone for ``hold_after_s``)
  is recorded as ``meta["handover_complete_s"]`` and the trial goes on
  until the object has rested on the shelf, touched by no hand and within
  1 cm of one place (a placed object may rock a little), for
  ``hold_after_s``: ``meta["placed_s"]`` is that time (the end of the
  trial) and ``meta["placed_pose"]`` the object's pose ``[p; q]`` then.
  ``end_reason`` stays ``"complete"``
  (the handover did complete) when it is placed and when time runs out
  first (``placed_s`` is then ``None``); a drop while carrying is ``"drop"``.
* ``meta["shelf"]`` says where it is (``spot``, ``top_z_m``, ``top_centre``,
  ``size_m``), ``meta["object_start"]`` where the object started, and
  ``/truth/shelf/contact`` whether the object touches it at each tick.

A robot with an eye-in-hand camera (:attr:`~handoverkit.sim.scene.RobotBodySpec.camera`)
gets a :class:`~handoverkit.sim.camera.CameraRenderer` for the trial: a child
process started when :meth:`World.run` starts, before the loop, and closed
when the trial ends (or fails). Its body asks for a render at each capture
tick and collects it at the delivery tick, so the rendering overlaps the
physics ticks in between; the frames seen depend on the simulated clock
alone. ``meta["cameras"]`` says, per role, how many frames were rendered and
how long the child took per frame. Without a camera no process is started
and nothing changes.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError
from handoverkit.mechanics import GRAVITY
from handoverkit.party import Command, Observation, Party, Role
from handoverkit.sim.bodies import HumanBody, RobotBody
from handoverkit.sim.camera import CameraRenderer
from handoverkit.sim.scene import RobotBodySpec, Scene
from handoverkit.sim.sensors import CameraStream
from handoverkit.spatial import matrix_from_quat
from handoverkit.trial import Trial

__all__ = ["TrialTiming", "World", "WorldResult"]

_DROP_LINGER_S = 0.3
_REST_DRIFT_M = 0.01  # an object on the shelf that stays this close to one place rests there
_DROP_HEIGHT_M = 0.2  # a CoM below this has fallen

_RAW_OBJECT_QVEL = "/_raw/object/qvel"


@dataclass(frozen=True)
class TrialTiming:
    """When a trial's cues come and when it ends.

    Attributes:
        settle_s: physics settling before calibration (the "calibrate" cue), s.
        calibration_s: static period for F/T calibration (seed 000 VI-2), s;
            the "go" cue comes at ``settle_s + calibration_s``.
        timeout_s: the trial ends unfinished after this long, s.
        hold_after_s: how long the receiver must hold the object alone before
            the trial ends as complete (and, with a shelf and a robot
            receiver, how long the placed object must rest on it), s.
    """

    settle_s: float = 0.3
    calibration_s: float = 0.5
    timeout_s: float = 10.0
    hold_after_s: float = 0.8

    def __post_init__(self) -> None:
        for name in ("settle_s", "calibration_s", "timeout_s", "hold_after_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and v >= 0
            ):
                raise ConfigError(f"TrialTiming.{name}: expected a finite number >= 0, got {v!r}")
        if self.timeout_s <= self.t_go_s:
            raise ConfigError(
                f"TrialTiming.timeout_s: expected more than settle_s + calibration_s "
                f"({self.t_go_s} s), got {self.timeout_s}"
            )

    @property
    def t_go_s(self) -> float:
        """Time of the start signal: after settling and calibration."""
        return self.settle_s + self.calibration_s


@dataclass
class WorldResult:
    """What :meth:`World.run` returns."""

    trial: Trial
    end_reason: str
    wall_time_s: float
    sim_time_s: float
    frames: list[tuple[float, np.ndarray]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class _Seat:
    """One body and the party driving it, with its per-trial loop state."""

    __slots__ = ("body", "cmd", "cues", "name", "obs", "party", "period", "role", "step_us")

    def __init__(self, name: str, body: RobotBody | HumanBody, party: Party, period: int) -> None:
        self.name = name
        self.body = body
        self.party = party
        self.role: Role = party.role
        self.period = period
        self.cues: tuple[str, ...] = ()
        self.obs: Observation | None = None
        self.cmd: Command | None = None
        self.step_us = math.nan


class World:
    """Runs one trial of a :class:`Scene` with one party per body.

    Args:
        scene: the built MuJoCo scene (its bodies and the object).
        parties: body name -> the :class:`~handoverkit.party.Party` driving it;
            one party's ``role`` is ``GIVER``, the other's ``RECEIVER``, and
            the giver's body is the one the scene starts with the object in hand.
        rng: the trial's generator (sensor noise and biases are drawn from it,
            body by body in the scene's order).
        timing: the trial's cues and limits.
        meta: metadata copied into the trial (seed, names...).

    Raises:
        ConfigError: parties that do not match the scene's bodies, or roles
            that are not one giver and one receiver holding as the scene says.
    """

    def __init__(
        self,
        scene: Scene,
        parties: Mapping[str, Party],
        rng: np.random.Generator,
        timing: TrialTiming | None = None,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.scene = scene
        self.rng = rng
        self.timing = timing or TrialTiming()
        self.meta = dict(meta or {})
        if set(parties) != set(scene.bodies):
            raise ConfigError(
                f"World.parties: expected one party for each body {sorted(scene.bodies)}, "
                f"got {sorted(parties)}"
            )
        dt = float(scene.model.opt.timestep)
        self.seats: dict[str, _Seat] = {}
        for name, body in scene.bodies.items():  # the scene's order: sensors draw in it
            party = parties[name]
            if not isinstance(getattr(party, "role", None), Role):
                raise ConfigError(f"World.parties[{name!r}]: expected a Party with a role")
            period_s = float(getattr(party, "period_s", dt) or dt)
            period = max(1, round(period_s / dt))
            body.make_sensors(scene.spec.sensors, rng)
            self.seats[name] = _Seat(name, body, party, period)
        roles = [s.role for s in self.seats.values()]
        if sorted(r.value for r in roles) != ["giver", "receiver"]:
            raise ConfigError(
                "World.parties: expected one giver and one receiver, got "
                f"{ {n: s.role.value for n, s in self.seats.items()} }"
            )
        self.giver = next(s for s in self.seats.values() if s.role is Role.GIVER)
        self.receiver = next(s for s in self.seats.values() if s.role is Role.RECEIVER)
        if self.giver.name != scene.spec.giver:
            where = (
                f"in {scene.spec.giver!r}'s hand"
                if scene.spec.object_start == "hand"
                else f"on the shelf for {scene.spec.giver!r} to pick up"
            )
            raise ConfigError(
                f"World.parties: the giver party drives {self.giver.name!r}, but the scene "
                f"starts with the object {where}"
            )
        # With a shelf, a robot receiver goes on to place the object there (h2r).
        self.places_on_shelf = scene.spec.shelf is not None and isinstance(
            self.receiver.body, RobotBody
        )
        self._partner = {self.giver.name: self.receiver, self.receiver.name: self.giver}

    def parties_meta(self) -> dict[str, dict[str, Any]]:
        """``meta["parties"]``: role -> the body, its kind, the party's name (a robot's base pose).

        A robot's entry also has ``"base"``: its base pose ``[x, y, z, qw, qx,
        qy, qz]`` in the world (the recording's ``/tf_static``), and ``"hand"``:
        the hand's mass, CoM (hand frame), yaw on the flange and TCP offset, what
        an offline analysis needs to remove the hand's own weight and inertia
        from the wrist F/T (:func:`handoverkit.learning.cost.external_wrench`).
        """
        out: dict[str, dict[str, Any]] = {}
        for s in (self.giver, self.receiver):
            entry: dict[str, Any] = {
                "body": s.name,
                "kind": s.body.kind,
                "name": str(getattr(s.party, "name", type(s.party).__name__)),
            }
            spec = self.scene.spec.body(s.name)
            if isinstance(s.body, RobotBody) and isinstance(spec, RobotBodySpec):
                entry["base"] = [*map(float, spec.base_pos), *map(float, spec.base_quat)]
                h = spec.hand
                entry["hand"] = {  # the robot's own model of its hand (its payload settings)
                    "mass_kg": float(h.mass_kg),
                    "com_m": [float(x) for x in h.com_m],
                    "yaw_rad": float(h.yaw_rad),
                    "tcp_z_m": float(h.tcp_z_m),
                }
            out[s.role.value] = entry
        return out

    # -- the loop ---------------------------------------------------------

    def run(self, progress: bool = False) -> WorldResult:
        """Run the trial to its end; returns the recorded :class:`Trial`.

        Raises:
            NotAvailableError: a robot has a camera and no OpenGL context can
                be made for its renderer.
        """
        with contextlib.ExitStack() as stack:
            cameras = self._start_cameras(stack)
            return self._run(progress, cameras)

    def _start_cameras(
        self, stack: contextlib.ExitStack
    ) -> list[tuple[str, CameraStream, CameraRenderer]]:
        """A renderer per robot camera, closed (and the stream detached) when ``stack`` closes.

        They start before the jit warm-up so that their GL contexts are made
        meanwhile. Returns ``(role, stream, renderer)`` triples.
        """
        out = []
        for seat in (self.giver, self.receiver):
            body = seat.body
            if not isinstance(body, RobotBody) or body.camera_stream is None:
                continue
            stream = body.camera_stream
            assert body.camera_name is not None  # a stream exists only with a camera
            renderer = stack.enter_context(
                CameraRenderer(self.scene.model, body.camera_name, sensor=stream.params)
            )
            stack.callback(stream.reset, 0.0, None)  # after the trial: no renderer attached
            out.append((seat.role.value, stream, renderer))
        return out

    def _run(
        self, progress: bool, cameras: list[tuple[str, CameraStream, CameraRenderer]]
    ) -> WorldResult:
        from handoverkit.sim.recorder import TickRecorder

        sc = self.scene
        timing = self.timing
        m, d = sc.model, sc.data
        dt = float(m.opt.timestep)
        n_max = int(np.ceil(timing.timeout_s / dt)) + 2
        rec = TickRecorder(n_max)
        seats = (self.giver, self.receiver)
        self._declare(rec)
        t_cal = timing.settle_s
        t_go = timing.t_go_s
        t0_s = float(d.time)
        for seat in seats:
            for sensor in seat.body.sensors():
                sensor.reset(t0_s)
        for _, stream, renderer in cameras:
            stream.reset(t0_s, renderer)

        jit.warm_up(progress)  # compile or load the kernels before their first use
        for _, _, renderer in cameras:
            renderer.wait_ready()  # NotAvailableError here, before the first tick
        mujoco.mj_forward(m, d)
        contacts = sc.contacts.update(d)
        self._push_sensors(t0_s, contacts)
        for seat in seats:
            seat.obs = seat.body.observe(t0_s, ())
            seat.party.reset(seat.obs)
            seat.cmd = Command(
                p_world_target=seat.obs.p_world_ee, q_world_target=seat.obs.q_world_ee
            )
            seat.cues = ()

        giver, receiver = self.giver.name, self.receiver.name
        end_reason = "timeout"
        t_end_pending: float | None = None
        alone_since: float | None = None
        giver_touch_last = 0.0
        places = self.places_on_shelf
        t_complete: float | None = None  # the handover completed (a robot then places it)
        t_placed: float | None = None
        placed_pose: list[float] | None = None
        rest_since: float | None = None
        rest_at = np.zeros(3)  # where the object was when it came to rest
        given = sc.spec.object_start == "hand"  # the giver has held it (off the shelf)
        bar = _progress(progress, timing.timeout_s)
        wall0 = time.perf_counter()
        last_bar = 0.0
        frames: list[tuple[float, np.ndarray]] = []
        next_frame = 0.0
        for tick in range(n_max - 1):
            # Positions and velocities of this tick (kinematics, Jacobians, mass
            # matrix); contact forces and the F/T reading are those of the last
            # solver pass, 1 ms old, as on hardware.
            mujoco.mj_step1(m, d)
            t = float(d.time)
            self._push_sensors(t, contacts)
            if t >= next_frame:  # states for an optional video, 30 fps
                frames.append((t, d.qpos.copy()))
                next_frame += 1.0 / 30.0
            cues: tuple[str, ...] = ()
            if abs(t - t_cal) < 0.5 * dt:
                cues = ("calibrate",)
            elif abs(t - t_go) < 0.5 * dt:
                cues = ("go",)
                rec.add_text("/world/cue", t, "go", only_changes=False)
            for seat in seats:
                if cues:
                    seat.cues = seat.cues + cues
                if tick % seat.period == 0:
                    obs = seat.body.observe(t, seat.cues)
                    c0 = time.perf_counter_ns()
                    seat.cmd = seat.party.step(obs)
                    seat.step_us = (time.perf_counter_ns() - c0) * 1e-3
                    seat.obs = obs
                    seat.cues = ()
                else:
                    seat.step_us = math.nan
            for seat in seats:
                seat.body.apply(seat.cmd)  # type: ignore[arg-type]
            self._record(rec, t, contacts)

            mujoco.mj_step2(m, d)
            t = float(d.time)
            contacts = sc.contacts.update(d)

            # -- termination (the simulator's judgement, never a party's)
            touching = contacts.touching
            if touching[giver]:
                giver_touch_last = t
                given = given or not contacts.object_on_shelf
            if t_complete is None:
                holds_alone = (
                    given
                    and touching[receiver]
                    and not touching[giver]
                    and not contacts.object_on_environment
                    and not contacts.object_on_shelf
                )
                if holds_alone:
                    alone_since = t if alone_since is None else alone_since
                    if t - alone_since >= timing.hold_after_s and t_end_pending is None:
                        end_reason = "complete"
                        t_complete = t
                        if not places:
                            break
                else:
                    alone_since = None
            else:  # carrying it to the shelf: done when it rests there, untouched
                rests = (
                    contacts.object_on_shelf
                    and not touching[giver]
                    and not touching[receiver]
                    and not contacts.object_on_environment
                )
                if rests:
                    p_obj = d.xpos[sc.object_body]
                    if rest_since is None or np.linalg.norm(p_obj - rest_at) > _REST_DRIFT_M:
                        rest_since, rest_at = t, p_obj.copy()  # (again) from here
                    if t - rest_since >= timing.hold_after_s and t_end_pending is None:
                        t_placed = t
                        placed_pose = sc.object_pose().tolist()
                        break
                else:
                    rest_since = None
            if t_end_pending is None and (
                contacts.object_on_environment or d.xipos[sc.object_body, 2] < _DROP_HEIGHT_M
            ):
                end_reason = "drop"
                t_end_pending = t + _DROP_LINGER_S
            if t_end_pending is not None and t >= t_end_pending:
                break
            if t >= timing.timeout_s:
                if t_end_pending is None and t_complete is None:
                    end_reason = "timeout"
                break
            if bar is not None and t - last_bar >= 0.1:
                bar.update(t - last_bar)
                last_bar = t
        wall = time.perf_counter() - wall0
        if bar is not None:
            bar.close()
        sim_time = float(d.time)
        meta = dict(self.meta)
        parties = self.parties_meta()
        robots = [role for role, p in parties.items() if p["kind"] == "robot"]
        meta.update(
            parties=parties,
            t_go_s=t_go,
            t_calibrate_s=t_cal,
            timeout_s=timing.timeout_s,
            end_reason=end_reason,
            wall_time_s=wall,
            sim_time_s=sim_time,
            compiled_kernels=jit.ENABLED,
            dt_s=dt,
            giver_last_contact_s=giver_touch_last,
            object_mass_kg=sc.object_spec.mass_kg,
        )
        if len(robots) == 1:
            meta["robot_role"] = robots[0]  # the one robot of r2h / h2r
        if cameras:
            meta["cameras"] = {
                role: {
                    "camera": renderer.camera,
                    "frames": len(renderer.render_s),
                    "render_ms_mean": 1e3 * float(np.mean(renderer.render_s))
                    if renderer.render_s
                    else None,
                    "noise_ms_mean": 1e3 * float(np.mean(renderer.noise_s))
                    if renderer.noise_s
                    else None,
                }
                for role, _, renderer in cameras
            }
        shelf = sc.spec.shelf
        if shelf is not None:
            meta["shelf"] = {
                "spot": shelf.spot.tolist(),
                "top_z_m": shelf.top_z_m,
                "top_centre": list(shelf.top_centre),
                "size_m": list(shelf.size_m),
            }
            meta["object_start"] = sc.spec.object_start
            meta["handover_complete_s"] = t_complete
            if places:
                meta["placed_s"] = t_placed
                meta["placed_pose"] = placed_pose
        trial = rec.to_trial(meta)
        self._derive_truth(trial)
        return WorldResult(
            trial=trial,
            end_reason=end_reason,
            wall_time_s=wall,
            sim_time_s=sim_time,
            frames=frames,
        )

    def _push_sensors(self, t: float, contacts: Any) -> None:
        object_pose = self.scene.object_pose
        for seat in (self.giver, self.receiver):
            seat.body.push_sensors(t, contacts, self._partner[seat.name].body, object_pose)

    def _derive_truth(self, trial: Trial) -> None:
        """Ground-truth topics computed for all ticks at once from the raw state.

        ``/truth/object/twist`` (CoM twist from the free joint's velocity),
        ``/truth/object/accel`` (Newton-Euler on the two hands' contact
        wrenches plus gravity: exact for the forces the solver applied; other
        contacts count only while the object touches the environment, when
        the trial is ending anyway, or the shelf, whose support it leaves
        out) and ``/truth/giver/object_in_hand``.
        """
        sc = self.scene
        spec = sc.object_spec
        s_pose = trial.series("/truth/object/pose")
        t = s_pose.t
        pose = np.asarray(s_pose.values)
        qvel = trial.values(_RAW_OBJECT_QVEL)
        trial.remove(_RAW_OBJECT_QVEL)
        R = matrix_from_quat(pose[:, 3:])  # (n, 3, 3)
        r_com = R @ np.asarray(spec.p_obj_com, dtype=float)  # origin -> CoM, world
        omega = np.einsum("nij,nj->ni", R, qvel[:, 3:])
        v_com = qvel[:, :3] + np.cross(omega, r_com)
        trial.set_series("/truth/object/twist", t, np.hstack((v_com, omega)))
        total = trial.values("/truth/giver/wrench") + trial.values("/truth/receiver/wrench")
        J = np.einsum("nij,jk,nlk->nil", R, np.asarray(spec.inertia_com, dtype=float), R)
        Jw = np.einsum("nij,nj->ni", J, omega)
        a_ang = np.linalg.solve(J, (total[:, 3:] - np.cross(omega, Jw))[..., None])[..., 0]
        a_lin = total[:, :3] / spec.mass_kg + GRAVITY
        trial.set_series("/truth/object/accel", t, np.hstack((a_lin, a_ang)))
        hand = trial.values("/giver/ee/pose")
        R_hand = matrix_from_quat(hand[:, 3:])
        in_hand = np.einsum("nji,nj->ni", R_hand, pose[:, :3] - hand[:, :3])
        trial.set_series("/truth/giver/object_in_hand", t, in_hand)

    def _declare(self, rec: Any) -> None:
        """Reserve the columns of every topic written at every tick.

        The order here is the order in which :meth:`_record` writes one
        tick's values; a mismatch raises at the first tick.
        """
        g, r = self.giver, self.receiver
        widths: list[tuple[str, int, bool]] = [
            ("/truth/object/pose", 7, False),
            (_RAW_OBJECT_QVEL, 6, False),
            ("/truth/giver/wrench", 6, False),
            ("/truth/giver/contact", 1, False),
            ("/truth/receiver/wrench", 6, False),
            ("/truth/receiver/contact", 1, False),
            ("/truth/ground/contact", 1, False),
            ("/truth/collision", 1, False),
        ]
        if self.scene.spec.shelf is not None:
            widths.append(("/truth/shelf/contact", 1, False))
        for seat in (g, r):
            role = seat.role.value
            widths += [(f"/{role}/{topic}", k, False) for topic, k in seat.body.columns()]
            widths += [(f"/{role}/{topic}", k, True) for topic, k in seat.body.sparse_columns()]
        for topic, k, sparse in widths:
            rec.declare(topic, k, sparse=sparse)
        self._signal_prefix = {s.name: f"/{s.role.value}/signal/" for s in (g, r)}
        self._phase_topic = {s.name: f"/{s.role.value}/phase" for s in (g, r)}
        self._phase_last: dict[str, str | None] = {g.name: None, r.name: None}
        self._last_cmd: dict[str, Command | None] = {g.name: None, r.name: None}

    def _record(self, rec: Any, t: float, contacts: Any) -> None:
        """Write one tick: a flat list in :meth:`_declare`'s order, one row assignment."""
        sc = self.scene
        d = sc.data
        b = sc.object_body
        va = sc.object_vadr
        g, r = self.giver, self.receiver
        # Ground truth (for scoring only). Raw state only; twist, acceleration
        # and the object in the giver's hand are derived for all ticks at once
        # when the trial ends (_derive_truth).
        v = d.xipos[b].tolist()
        v += d.xquat[b].tolist()
        v += d.qvel[va : va + 6].tolist()
        wrench = contacts.wrench_on_object
        touching = contacts.touching
        v += wrench[g.name].tolist()
        v.append(1.0 if touching[g.name] else 0.0)
        v += wrench[r.name].tolist()
        v.append(1.0 if touching[r.name] else 0.0)
        v.append(1.0 if contacts.object_on_environment else 0.0)
        v.append(1.0 if contacts.parties_collide else 0.0)
        if sc.spec.shelf is not None:
            v.append(1.0 if contacts.object_on_shelf else 0.0)
        # What each party sensed and commanded.
        for seat in (g, r):
            obs, cmd = seat.obs, seat.cmd
            assert obs is not None and cmd is not None
            seat.body.values(obs, cmd, seat.step_us, v)
            if cmd is not self._last_cmd[seat.name]:  # a new decision this tick
                self._last_cmd[seat.name] = cmd
                phase = cmd.phase or "-"
                if phase != self._phase_last[seat.name]:
                    self._phase_last[seat.name] = phase
                    rec.add_text(self._phase_topic[seat.name], t, phase)
                if cmd.signals:
                    rec.add_scalars(self._signal_prefix[seat.name], t, cmd.signals)
        row = rec.begin_tick(t)
        if len(v) != row.shape[0]:
            raise RuntimeError(f"World._record: wrote {len(v)} values, declared {row.shape[0]}")
        row[:] = v


def _progress(enabled: bool, total_s: float) -> Any:
    """A rich progress bar over simulated seconds, or ``None``."""
    if not enabled:
        return None
    from handoverkit.progress import SimProgress

    return SimProgress(total_s, description="simulating")
