"""The world loop: 1 ms physics, sensors at their rates, one Party per side.

Each tick (DESIGN.md, "Layers"):

1. contacts of the last step are classified (ground truth, for scoring and
   for the simulated tactile pads);
2. every sensor is offered the true value and delivers what is due after its
   latency;
3. each party gets the :class:`~handoverkit.party.Observation` built from
   *delivered* samples only and returns a :class:`~handoverkit.party.Command`;
4. the robot's command goes through the Cartesian impedance law and the
   gripper law into joint torques and finger forces; the human's through its
   compliant arm model into forces on its hand;
5. every signal is recorded; physics advances one step.

The trial ends when the receiver has held the object alone for
``hold_after_s``, when the object touches anything but the hands (a drop;
recorded for a short while longer), or at ``timeout_s``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from handoverkit import jit
from handoverkit.mechanics import GRAVITY
from handoverkit.party import Command, Observation, Party, Role, TrackedPose
from handoverkit.sim.scene import Scene
from handoverkit.sim.sensors import SampledSensor
from handoverkit.spatial import matrix_from_quat
from handoverkit.trial import Trial

_DROP_LINGER_S = 0.3

_RAW_OBJECT_QVEL = "/_raw/object/qvel"

HUMAN_DECIMATION = 5
"""The simulated person decides every 5 ticks (200 Hz, well above human
sensorimotor bandwidth); its compliant arm acts on the hand at every tick."""


@dataclass
class WorldResult:
    """What :meth:`World.run` returns."""

    trial: Trial
    end_reason: str
    wall_time_s: float
    sim_time_s: float
    frames: list[tuple[float, np.ndarray]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class World:
    """Runs one trial of a :class:`Scene` with a robot party and a human party.

    Args:
        scene: the built MuJoCo scene (robot, human hand, object).
        robot: the robot controller (a Party).
        human: the simulated human (a Party).
        rng: the trial's generator (sensor noise and biases are drawn from it).
        meta: metadata copied into the trial (seed, names...).
    """

    def __init__(
        self,
        scene: Scene,
        robot: Party,
        human: Party,
        rng: np.random.Generator,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.scene = scene
        self.robot = robot
        self.human = human
        self.rng = rng
        self.meta = dict(meta or {})
        cfg = scene.config
        s = cfg.sensors
        self.ft = SampledSensor(s.ft, 6, rng)
        self.robot_fingers = SampledSensor(s.finger, 4, rng)
        self.human_fingers = SampledSensor(s.finger, 4, rng)
        pose_mask = np.array([1, 1, 1, 0, 0, 0, 0], dtype=bool)  # noise on position only
        self.tracker = SampledSensor(s.tracker, 7, rng, noise_mask=pose_mask)
        self.vision_robot = SampledSensor(s.vision, 7, rng, noise_mask=pose_mask)
        self.vision_object = SampledSensor(s.vision, 7, rng, noise_mask=pose_mask)
        self._poses: dict[str, TrackedPose] = {}
        self.roles = {
            "robot": Role.GIVER if cfg.scenario == "r2h" else Role.RECEIVER,
            "human": Role.RECEIVER if cfg.scenario == "r2h" else Role.GIVER,
        }

    # -- observations -----------------------------------------------------

    def _pose(self, key: str, sample: np.ndarray | None, stamp: float) -> TrackedPose | None:
        """The delivered pose sample of sensor ``key`` as a TrackedPose (built once per sample)."""
        if sample is None:
            return None
        cached = self._poses.get(key)
        if cached is not None and cached.stamp_s == stamp:
            return cached
        q = sample[3:7]
        n = float(np.sqrt(q @ q))
        q = q / n if math.isfinite(n) and n > 0 else q.copy()
        pose = TrackedPose(stamp_s=float(stamp), p_world=sample[:3].copy(), q_world=q)
        self._poses[key] = pose
        return pose

    def _robot_obs(self, t: float, cues: tuple[str, ...]) -> Observation:
        sc = self.scene
        s = sc.arm.read_state()  # overwritten next tick: the observation gets copies
        p_ft, q_ft = sc.ft_pose()
        w, _ = self.ft.read(t)
        fingers, _ = self.robot_fingers.read(t)
        tracked, stamp = self.tracker.read(t)
        return Observation(
            t_s=t,
            p_world_ee=s.p_world_tcp.copy(),
            q_world_ee=s.q_world_tcp.copy(),
            twist_world_ee=s.twist_tcp.copy(),
            wrench_ft=None if w is None else w.copy(),
            q_world_ft=q_ft,
            p_world_ft=p_ft,
            gripper_width_m=s.width,
            finger_normal_N=None if fingers is None else fingers[:2].copy(),
            finger_tangential_N=None if fingers is None else fingers[2:].copy(),
            partner=self._pose("tracker", tracked, stamp),
            cues=cues,
        )

    def _human_obs(self, t: float, cues: tuple[str, ...]) -> Observation:
        sc = self.scene
        p, q, twist = sc.human_pose_twist()
        fingers, _ = self.human_fingers.read(t)
        seen_robot, st_r = self.vision_robot.read(t)
        seen_obj, st_o = self.vision_object.read(t)
        return Observation(
            t_s=t,
            p_world_ee=p,
            q_world_ee=q,
            twist_world_ee=twist,
            gripper_width_m=sc.human_width(),
            finger_normal_N=None if fingers is None else fingers[:2].copy(),
            finger_tangential_N=None if fingers is None else fingers[2:].copy(),
            partner=self._pose("vision_robot", seen_robot, st_r),
            object=self._pose("vision_object", seen_obj, st_o),
            cues=cues,
        )

    # -- the loop ---------------------------------------------------------

    def run(self, progress: bool = False) -> WorldResult:
        """Run the trial to its end; returns the recorded :class:`Trial`."""
        from handoverkit.sim.recorder import TickRecorder

        sc = self.scene
        cfg = sc.config
        m, d = sc.model, sc.data
        dt = float(m.opt.timestep)
        n_max = int(np.ceil(cfg.timeout_s / dt)) + 2
        rec = TickRecorder(n_max)
        roles = self.roles
        rname = roles["robot"].value
        hname = roles["human"].value
        giver = "robot" if roles["robot"] is Role.GIVER else "human"
        receiver = "human" if giver == "robot" else "robot"
        self._declare(rec, rname, hname)
        t_cal = cfg.settle_s
        t_go = cfg.t_go_s
        for sensor in (
            self.ft,
            self.robot_fingers,
            self.human_fingers,
            self.tracker,
            self.vision_robot,
            self.vision_object,
        ):
            sensor.reset(float(d.time))

        jit.warm_up(progress)  # compile or load the kernels before their first use
        mujoco.mj_forward(m, d)
        contacts = sc.contacts.update(d)
        self._push_sensors(float(d.time), contacts)
        self.robot.reset(self._robot_obs(float(d.time), ()))
        self.human.reset(self._human_obs(float(d.time), ()))

        end_reason = "timeout"
        t_end_pending: float | None = None
        alone_since: float | None = None
        giver_touch_last = 0.0
        bar = _progress(progress, cfg.timeout_s)
        wall0 = time.perf_counter()
        last_bar = 0.0
        step_us = 0.0
        human_cues: tuple[str, ...] = ()
        obs_h = self._human_obs(float(d.time), ())  # replaced at tick 0
        cmd_h = Command(p_world_target=obs_h.p_world_ee, q_world_target=obs_h.q_world_ee)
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

            obs_r = self._robot_obs(t, cues)
            t0 = time.perf_counter_ns()
            cmd_r = self.robot.step(obs_r)
            step_us = (time.perf_counter_ns() - t0) * 1e-3
            human_cues = human_cues + cues
            if tick % HUMAN_DECIMATION == 0:
                obs_h = self._human_obs(t, human_cues)
                cmd_h = self.human.step(obs_h)
                human_cues = ()

            tau = sc.apply_robot_command(cmd_r)
            sc.apply_human_command(cmd_h)
            self._record(rec, t, contacts, obs_r, cmd_r, obs_h, cmd_h, tau, step_us)

            mujoco.mj_step2(m, d)
            t = float(d.time)
            contacts = sc.contacts.update(d)

            # -- termination (the simulator's judgement, never a controller's)
            if contacts.touching[giver]:
                giver_touch_last = t
            holds_alone = (
                contacts.touching[receiver]
                and not contacts.touching[giver]
                and not contacts.object_on_environment
            )
            if holds_alone:
                alone_since = t if alone_since is None else alone_since
                if t - alone_since >= cfg.hold_after_s and t_end_pending is None:
                    end_reason = "complete"
                    break
            else:
                alone_since = None
            if t_end_pending is None and (
                contacts.object_on_environment or sc.object_pos()[2] < 0.2
            ):
                end_reason = "drop"
                t_end_pending = t + _DROP_LINGER_S
            if t_end_pending is not None and t >= t_end_pending:
                break
            if t >= cfg.timeout_s:
                end_reason = "timeout" if t_end_pending is None else end_reason
                break
            if bar is not None and t - last_bar >= 0.1:
                bar.update(t - last_bar)
                last_bar = t
        wall = time.perf_counter() - wall0
        if bar is not None:
            bar.close()
        sim_time = float(d.time)
        meta = dict(self.meta)
        meta.update(
            robot_role=rname,
            human_role=hname,
            t_go_s=t_go,
            t_calibrate_s=t_cal,
            timeout_s=cfg.timeout_s,
            end_reason=end_reason,
            wall_time_s=wall,
            sim_time_s=sim_time,
            compiled_kernels=jit.ENABLED,
            dt_s=dt,
            giver_last_contact_s=giver_touch_last,
            object_mass_kg=sc.object_spec.mass_kg,
        )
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
        sc = self.scene
        self.ft.push(t, sc.ft_true())
        if self.robot_fingers.due(t):
            rn, rt = contacts.pad_normal_N["robot"], contacts.pad_tangential_N["robot"]
            self.robot_fingers.push(t, np.concatenate((rn, rt)))
        if self.human_fingers.due(t):
            hn, ht = contacts.pad_normal_N["human"], contacts.pad_tangential_N["human"]
            self.human_fingers.push(t, np.concatenate((hn, ht)))
        if self.tracker.due(t):
            p_h, q_h = sc.human_body.pose()
            self.tracker.push(t, np.concatenate((p_h, q_h)))
        if self.vision_robot.due(t):
            p_r, q_r = sc.arm.tcp_pose()
            self.vision_robot.push(t, np.concatenate((p_r, q_r)))
        if self.vision_object.due(t):
            # What a person sees is the object (its frame), not its centre of mass.
            d = sc.data
            b = sc.object_body
            self.vision_object.push(t, np.concatenate((d.xpos[b], d.xquat[b])))

    def _derive_truth(self, trial: Trial) -> None:
        """Ground-truth topics computed for all ticks at once from the raw state.

        ``/truth/object/twist`` (CoM twist from the free joint's velocity),
        ``/truth/object/accel`` (Newton-Euler on the two hands' contact
        wrenches plus gravity: exact for the forces the solver applied; other
        contacts count only while the object touches the environment, when
        the trial is ending anyway) and ``/truth/giver/object_in_hand``.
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

    def _declare(self, rec: Any, rname: str, hname: str) -> None:
        """Reserve the columns of every topic written at every tick.

        The order here is the order in which :meth:`_record` writes one
        tick's values; a mismatch raises at the first tick.
        """
        n_j = self.scene.arm.n_joints
        widths = [
            ("/truth/object/pose", 7),
            (_RAW_OBJECT_QVEL, 6),
            (f"/truth/{rname}/wrench", 6),
            (f"/truth/{rname}/contact", 1),
            (f"/truth/{hname}/wrench", 6),
            (f"/truth/{hname}/contact", 1),
            ("/truth/ground/contact", 1),
            ("/truth/collision", 1),
        ]
        for role in (rname, hname):
            widths += [
                (f"/{role}/ee/pose", 7),
                (f"/{role}/ee/twist", 6),
                (f"/{role}/grip/force_cmd", 1),
                (f"/{role}/grip/force", 1),
                (f"/{role}/grip/width", 1),
                (f"/{role}/cmd/pose", 7),
                (f"/{role}/cmd/twist", 6),
            ]
        widths += [
            (f"/{rname}/joint/position", n_j),
            (f"/{rname}/joint/effort", n_j),
            (f"/{rname}/step_us", 1),
        ]
        for topic, k in widths:
            rec.declare(topic, k)
        rec.declare(f"/{rname}/ft/wrench", 6, sparse=True)  # from the first delivered sample
        self._ft_absent = [0.0] + [math.nan] * 6
        self._signal_prefix = {"robot": f"/{rname}/signal/", "human": f"/{hname}/signal/"}
        self._phase_topic = {"robot": f"/{rname}/phase", "human": f"/{hname}/phase"}
        self._phase_last: dict[str, str | None] = {"robot": None, "human": None}

    def _record(
        self,
        rec: Any,
        t: float,
        contacts: Any,
        obs_r: Observation,
        cmd_r: Command,
        obs_h: Observation,
        cmd_h: Command,
        tau: np.ndarray,
        step_us: float,
    ) -> None:
        """Write one tick: a flat list in :meth:`_declare`'s order, one row assignment."""
        sc = self.scene
        d = sc.data
        b = sc.object_body
        va = sc.object_vadr
        # Ground truth (for scoring only). Raw state only; twist, acceleration
        # and the object in the giver's hand are derived for all ticks at once
        # when the trial ends (_derive_truth).
        v = d.xipos[b].tolist()
        v += d.xquat[b].tolist()
        v += d.qvel[va : va + 6].tolist()
        wrench = contacts.wrench_on_object
        touching = contacts.touching
        v += wrench["robot"].tolist()
        v.append(1.0 if touching["robot"] else 0.0)
        v += wrench["human"].tolist()
        v.append(1.0 if touching["human"] else 0.0)
        v.append(1.0 if contacts.object_on_environment else 0.0)
        v.append(1.0 if contacts.parties_collide else 0.0)
        # What each party sensed and commanded.
        for party, obs, cmd in (("robot", obs_r, cmd_r), ("human", obs_h, cmd_h)):
            v += obs.p_world_ee.tolist()
            v += obs.q_world_ee.tolist()
            v += obs.twist_world_ee.tolist()
            v.append(cmd.grip_force_N)
            fn = obs.finger_normal_N
            v.append(math.nan if fn is None else 0.5 * float(fn[0] + fn[1]))
            v.append(obs.gripper_width_m)
            v += cmd.p_world_target.tolist()
            v += cmd.q_world_target.tolist()
            v += cmd.twist_target.tolist()
            phase = cmd.phase or "-"
            if phase != self._phase_last[party]:
                self._phase_last[party] = phase
                rec.add_text(self._phase_topic[party], t, phase)
            if cmd.signals:
                rec.add_scalars(self._signal_prefix[party], t, cmd.signals)
        v += sc.arm.q().tolist()
        v += tau.tolist()
        v.append(step_us)
        w = obs_r.wrench_ft
        if w is None:
            v += self._ft_absent
        else:
            v.append(1.0)  # the sparse topic's presence column
            v += w.tolist()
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
