"""Median cost of the per-tick building blocks, in microseconds, both paths.

    python benchmarks/bench_components.py

Everything here runs inside the 1 kHz loop. Each figure is the median of
repeated ``timeit`` batches on a mid-trial state; set OPENBLAS_NUM_THREADS=1
(done here) as the control process does. The benchmark runs itself twice, in
child processes with ``HANDOVERKIT_JIT=0`` (the numpy references) and with the
compiled kernels (:mod:`handoverkit.jit`), and prints both columns. Indented
rows are parts of the row above them. The last rows are whole-trial loops:
wall time per 1 ms tick of a 3 s r2h trial, with the threshold controller and
with a robot that repeats one command (the world's own cost), and the first
of them over the bare ``mj_step``.

    python benchmarks/bench_components.py --grasp

runs only the grasp-force rows (no MuJoCo world), the slip-avoiding law of
seed 004 eq. 3 as one fingertip's tactile loop drives it at 500 Hz: a
closed-loop stream (the measured grip is the last command) with a slowly
growing tangential load and a small, wavering torsional moment, in dynamic
mode. Those rows time each call alone (``perf_counter_ns``, its own cost of
some 0.1 us included) and give the median and the p99 over the stream, the
lowest of ``--rounds`` passes. The law has no compiled kernel (plain floats
in both columns), so its two columns differ only by noise.

    python benchmarks/bench_components.py --dmp

runs only the rows of seed 001's ``dmp-policy`` controller (no MuJoCo world),
on the packaged policy's giver arm, stepped at 1 kHz from "go" for 2 s:
``CartesianDMP.step`` (kernel or float reference), its ``twist``, the
stiffness of both LWR profiles at ``t / tau`` (one kernel call, or
``lwr_value`` twice), ``lwr_value`` alone (no kernel: the same in both
columns), and ``DMPPolicyController.step`` on synthetic observations (the
clock and the "go" cue are all it reads). Timed per call as the grasp-force
rows are. These rows are also part of the full run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
import timeit

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import mujoco


def _median_us(fn, number: int = 500, repeat: int = 7) -> float:
    fn()
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--grasp", action="store_true", help="only the grasp-force rows")
    ap.add_argument("--dmp", action="store_true", help="only the dmp-policy controller's rows")
    ap.add_argument("--rounds", type=int, default=5, help="passes per grasp-force row")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        if args.grasp or args.dmp:
            rows = _grasp_rows(args.rounds) if args.grasp else {}
            rows.update(_dmp_rows(args.rounds) if args.dmp else {})
        else:
            rows = _measure(args.rounds)
        print(json.dumps(rows))
        return
    columns = {}
    for label, flag in (("numpy", "0"), ("compiled", "1")):
        env = dict(os.environ, HANDOVERKIT_JIT=flag)
        cmd = [sys.executable, __file__, "--child", f"--rounds={args.rounds}"]
        cmd += ["--grasp"] if args.grasp else []
        cmd += ["--dmp"] if args.dmp else []
        out = subprocess.run(cmd, env=env, check=True, capture_output=True).stdout
        columns[label] = json.loads(out.decode().strip().splitlines()[-1])
    print(f"{'us per call (median unless named)':44s} {'numpy':>9s} {'compiled':>9s}")
    for name, ref in columns["numpy"].items():
        fast = columns["compiled"][name]
        print(f"{name:44s} {ref:9.1f} {fast:9.1f}")
    if args.grasp or args.dmp:
        return
    loop = "world loop per tick, threshold controller"
    ratios = [columns[c][loop] / columns[c]["physics mj_step"] for c in ("numpy", "compiled")]
    print(f"{'world loop / mj_step':44s} {ratios[0]:8.1f}x {ratios[1]:8.1f}x")


def _measure(grasp_rounds: int = 5) -> dict[str, float]:
    from handoverkit import jit
    from handoverkit.runner import RunOptions, build_config, build_world

    world = build_world(build_config(RunOptions()))  # r2h: the robot gives
    jit.warm_up()
    sc = world.scene
    m, d = sc.model, sc.data
    robot_seat, human_seat = world.seats["robot"], world.seats["human"]
    robot, human = robot_seat.body, human_seat.body
    arm, impedance = robot.arm, robot.impedance
    for _ in range(300):
        mujoco.mj_step(m, d)
    t = float(d.time)
    contacts = sc.contacts.update(d)
    world._push_sensors(t, contacts)
    obs_r = robot.observe(t, ())
    obs_h = human.observe(t, ())
    robot_seat.party.reset(obs_r)
    human_seat.party.reset(obs_h)
    cmd_r = robot_seat.party.step(obs_r)
    cmd_h = human_seat.party.step(obs_h)
    s = arm.read_state()
    state = (s.J, s.twist_tcp, s.p_world_tcp, s.q_world_tcp, cmd_r, s.bias, s.M, s.q, s.dq)
    tau = impedance.torque(*state)
    rows = {
        "physics mj_step": lambda: mujoco.mj_step(m, d),
        "contacts.update": lambda: sc.contacts.update(d),
        "robot observe": lambda: robot.observe(t, ()),
        "ThresholdController.step": lambda: robot_seat.party.step(obs_r),
        "robot apply (impedance + gripper)": lambda: robot.apply(cmd_r),
        "  Arm.read_state": arm.read_state,
        "  ImpedanceController.torque": lambda: impedance.torque(*state),
        "  Arm.set_torque": lambda: arm.set_torque(tau),
        "Arm F/T reading and pose": lambda: (arm.ft_wrench_tool_on_arm(), arm.ft_pose()),
        "SimulatedHuman.step": lambda: human_seat.party.step(obs_h),
        "HumanBody.apply": lambda: human.apply(cmd_h),
    }
    out = {name: _median_us(fn) for name, fn in rows.items()}
    out.update(_grasp_rows(grasp_rounds))
    out.update(_dmp_rows(grasp_rounds))
    out["world loop per tick, threshold controller"] = _loop_us(None)
    out["world loop per tick, constant command"] = _loop_us(_Constant)
    return out


def _grasp_stream(n: int = 2500, dt_s: float = 2e-3) -> list[tuple[float, float, float]]:
    """``(t, f_t, tau_n)`` of one fingertip at 500 Hz: a handover's slowly rising load.

    The tangential load grows from 0.5 N to 3 N over the stream (the partner
    takes or hands over the weight) and the torsional moment wavers around
    2 mN m; both carry tactile noise from a seeded generator.
    """
    import numpy as np

    rng = np.random.default_rng(0)
    t = np.arange(n) * dt_s
    f_t = 0.5 + 2.5 * t / t[-1] + rng.normal(0.0, 0.02, n)
    tau_n = 0.002 + 0.001 * np.sin(2.0 * math.pi * 0.7 * t) + rng.normal(0.0, 2e-4, n)
    return list(zip(t.tolist(), f_t.tolist(), tau_n.tolist(), strict=True))


def _grasp_rows(rounds: int = 5) -> dict[str, float]:
    """Median and p99 per call of ``GraspForceController.step`` and ``min_normal_force``, us.

    Each call is timed alone; each figure is the lowest of ``rounds`` passes
    over the stream (the pass least disturbed by other processes).
    """
    from handoverkit.control import GraspForceController, min_normal_force
    from handoverkit.control.limit_surface import LimitSurfaceParams

    stream = _grasp_stream()
    dt_s = stream[1][0] - stream[0][0]
    ls = LimitSurfaceParams()
    clock = time.perf_counter_ns

    def step_times() -> list[float]:
        ctrl = GraspForceController(mode="dynamic")
        f_n = 2.0  # N: the grip when the tactile loop starts
        out = []
        for _, f_t, tau_n in stream:
            t0 = clock()
            cmd = ctrl.step(dt_s, f_n, f_t, tau_n)
            out.append((clock() - t0) * 1e-3)
            f_n = cmd  # the gripper reaches the command by the next sample
        return out

    def solve_times() -> list[float]:
        out = []
        for _, f_t, tau_n in stream:
            t0 = clock()
            min_normal_force(f_t, tau_n, ls)
            out.append((clock() - t0) * 1e-3)
        return out

    out = {}
    for name, fn in (
        ("GraspForceController.step, 500 Hz", step_times),
        ("  min_normal_force", solve_times),
    ):
        fn()  # warm caches and branches
        runs = [sorted(fn()) for _ in range(rounds)]
        out[name] = min(statistics.median(r) for r in runs)
        out[f"{name}, p99"] = min(r[int(0.99 * (len(r) - 1))] for r in runs)
    return out


def _dmp_rows(rounds: int = 5, n: int = 2000) -> dict[str, float]:
    """Median per call of the ``dmp-policy`` controller's per-tick parts, us (module docstring).

    Each figure is the lowest median of ``rounds`` passes over ``n`` ticks of
    1 ms from "go" (the passes least disturbed by other processes).
    """
    import numpy as np

    from handoverkit import jit
    from handoverkit.controllers import ControllerContext
    from handoverkit.controllers.dmp_policy import DMPPolicyController, default_policy
    from handoverkit.hands import get_hand
    from handoverkit.motion.dmp import CartesianDMP
    from handoverkit.motion.lwr import StiffnessEvaluator, lwr_value
    from handoverkit.objects import get_object
    from handoverkit.party import Observation, Role
    from handoverkit.scenario import DualArmConfig

    jit.warm_up()
    policy = default_policy()
    arm_cfg = DualArmConfig().right  # the giver
    ctx = ControllerContext(
        role=Role.GIVER,
        object=get_object("hammer"),
        hand=get_hand(arm_cfg.hand),
        dt_s=0.001,
        start_pos=np.asarray(arm_cfg.start_pos, dtype=float),
        start_quat=np.asarray(arm_cfg.start_quat, dtype=float),
        retract_pos=np.asarray(arm_cfg.retract_pos, dtype=float),
    )
    arm = policy.giver
    dmp = CartesianDMP(arm.dmp, speed=policy.s_f)
    stiffness = StiffnessEvaluator(arm.stiffness)
    ctrl = DMPPolicyController(ctx, policy)
    xs = (np.arange(n) * 0.001 / dmp.tau_s).tolist()
    k_out = np.empty(6)
    t_go = 0.1
    obs = [
        Observation(
            t_s=t_go + k * 0.001,
            p_world_ee=ctx.start_pos.copy(),
            q_world_ee=ctx.start_quat.copy(),
            twist_world_ee=np.zeros(6),
            cues=("go",) if k == 0 else (),
        )
        for k in range(n + 1)
    ]
    clock = time.perf_counter_ns

    def dmp_step() -> list[float]:
        dmp.reset()
        out = []
        for _ in range(n):
            t0 = clock()
            dmp.step(0.001)
            out.append((clock() - t0) * 1e-3)
        return out

    def dmp_twist() -> list[float]:
        out = []
        for _ in range(n):
            t0 = clock()
            dmp.twist  # noqa: B018 - the property is what is timed
            out.append((clock() - t0) * 1e-3)
        return out

    def stiffness_pair() -> list[float]:
        out = []
        for x in xs:
            t0 = clock()
            stiffness.diagonal_into(x, k_out)
            out.append((clock() - t0) * 1e-3)
        return out

    def lwr_one() -> list[float]:
        out = []
        model = arm.stiffness.k_p
        for x in xs:
            t0 = clock()
            lwr_value(model, x)
            out.append((clock() - t0) * 1e-3)
        return out

    def controller_step() -> list[float]:
        ctrl.reset(obs[0])
        ctrl.step(obs[0])  # "go": the DMP starts
        out = []
        for o in obs[1:]:
            t0 = clock()
            ctrl.step(o)
            out.append((clock() - t0) * 1e-3)
        return out

    rows = {}
    for name, fn in (
        ("CartesianDMP.step, 1 ms", dmp_step),
        ("  CartesianDMP.twist", dmp_twist),
        ("StiffnessEvaluator.diagonal_into (K_p, K_o)", stiffness_pair),
        ("  lwr_value, one profile (no kernel)", lwr_one),
        ("DMPPolicyController.step, moving", controller_step),
    ):
        fn()  # warm caches and branches
        rows[name] = min(statistics.median(fn()) for _ in range(rounds))
    return rows


class _Constant:
    """A robot party that repeats its first command: the world's own cost per tick."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.role = inner.role
        self.cmd = None

    def reset(self, obs) -> None:
        self.inner.reset(obs)
        self.cmd = self.inner.step(obs)

    def step(self, obs):
        return self.cmd


def _loop_us(wrapper, runs: int = 3) -> float:
    """Wall time of a whole 3 s r2h trial's loop per tick, us: the least of ``runs`` trials.

    The least is the figure least disturbed by whatever else the machine runs.
    """
    from handoverkit.runner import RunOptions, build_config, build_world

    best = float("inf")
    for _ in range(runs):
        world = build_world(build_config(RunOptions(overrides={"timeout_s": 3.0})), wrapper)
        res = world.run()
        best = min(best, res.wall_time_s / len(res.trial.series("/truth/object/pose")) * 1e6)
    return best


if __name__ == "__main__":
    main()
