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
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import timeit

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import mujoco


def _median_us(fn, number: int = 500, repeat: int = 7) -> float:
    fn()
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    if "--child" in sys.argv:
        print(json.dumps(_measure()))
        return
    columns = {}
    for label, flag in (("numpy", "0"), ("compiled", "1")):
        env = dict(os.environ, HANDOVERKIT_JIT=flag)
        out = subprocess.run(
            [sys.executable, __file__, "--child"], env=env, check=True, capture_output=True
        ).stdout
        columns[label] = json.loads(out.decode().strip().splitlines()[-1])
    print(f"{'us per call (median)':44s} {'numpy':>9s} {'compiled':>9s}")
    for name, ref in columns["numpy"].items():
        fast = columns["compiled"][name]
        print(f"{name:44s} {ref:9.1f} {fast:9.1f}")
    loop = "world loop per tick, threshold controller"
    ratios = [columns[c][loop] / columns[c]["physics mj_step"] for c in ("numpy", "compiled")]
    print(f"{'world loop / mj_step':44s} {ratios[0]:8.1f}x {ratios[1]:8.1f}x")


def _measure() -> dict[str, float]:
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
    out["world loop per tick, threshold controller"] = _loop_us(None)
    out["world loop per tick, constant command"] = _loop_us(_Constant)
    return out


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
