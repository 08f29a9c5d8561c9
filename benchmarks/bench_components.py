"""Median cost of the per-tick building blocks, in microseconds, both paths.

    python benchmarks/bench_components.py

Everything here runs inside the 1 kHz loop. Each figure is the median of
repeated ``timeit`` batches on a mid-trial state; set OPENBLAS_NUM_THREADS=1
(done here) as the control process does. The benchmark runs itself twice, in
child processes with ``HANDOVERKIT_JIT=0`` (the numpy references) and with the
compiled kernels (:mod:`handoverkit.jit`), and prints both columns. The last
two lines are whole-trial loops: wall time per 1 ms tick of a 3 s r2h trial,
with the threshold controller and with a robot that repeats one command (the
world's own cost).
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
import numpy as np

from handoverkit.controllers import ControllerContext, make_controller
from handoverkit.human.behaviour import SimulatedHuman
from handoverkit.human.profiles import sample_human
from handoverkit.objects import get_object
from handoverkit.party import Role
from handoverkit.scenario import ScenarioConfig
from handoverkit.sim.scene import build_scene
from handoverkit.sim.world import World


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


def _measure() -> dict[str, float]:
    from handoverkit import jit

    jit.warm_up()
    cfg = ScenarioConfig()
    obj = get_object(cfg.object)
    hp = sample_human(cfg.human_profile, np.random.default_rng(0), Role.RECEIVER)
    sc = build_scene(cfg, obj, hp)
    m, d = sc.model, sc.data
    ctx = ControllerContext(
        role=Role.GIVER,
        object=obj,
        hand=sc.hand_params,
        dt_s=float(m.opt.timestep),
        start_pos=np.asarray(cfg.robot.start_pos),
        start_quat=np.asarray(cfg.robot.start_quat),
        retract_pos=np.asarray(cfg.robot.retract_pos),
    )
    robot = make_controller("threshold", ctx, {})
    human = SimulatedHuman(hp, Role.RECEIVER, obj=obj)
    world = World(sc, robot, human, np.random.default_rng(1))
    for _ in range(300):
        mujoco.mj_step(m, d)
    contacts = sc.contacts.update(d)
    world._push_sensors(float(d.time), contacts)
    obs_r = world._robot_obs(float(d.time), ())
    obs_h = world._human_obs(float(d.time), ())
    robot.reset(obs_r)
    human.reset(obs_h)
    cmd_r = robot.step(obs_r)
    cmd_h = human.step(obs_h)
    rows = {
        "physics mj_step": lambda: mujoco.mj_step(m, d),
        "contacts.update": lambda: sc.contacts.update(d),
        "robot Observation": lambda: world._robot_obs(float(d.time), ()),
        "ThresholdController.step": lambda: robot.step(obs_r),
        "impedance + gripper (apply_robot_command)": lambda: sc.apply_robot_command(cmd_r),
        "SimulatedHuman.step": lambda: human.step(obs_h),
        "HumanBody.apply": lambda: sc.apply_human_command(cmd_h),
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


def _loop_us(wrapper) -> float:
    """Wall time of a whole 3 s r2h trial's loop per tick, us."""
    from handoverkit.runner import RunOptions, build_config, build_world

    world = build_world(build_config(RunOptions(overrides={"timeout_s": 3.0})), wrapper)
    res = world.run()
    return res.wall_time_s / len(res.trial.series("/truth/object/pose")) * 1e6


if __name__ == "__main__":
    main()
