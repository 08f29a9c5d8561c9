"""Median and p99 of the fluid controller's ``step`` over the observations of real trials.

    python benchmarks/bench_fluid.py [--seed 0] [--rounds 5] [--model MODEL.json]
                                     [--save obs.pkl | --load obs.pkl]

Simulates one ``r2h`` trial (the robot gives) and one ``h2r`` trial (the
robot receives) with the ``fluid`` controller, recording every observation
its robot receives, then feeds the recorded observations to a fresh
controller of the same context, ``--rounds`` times per role (the roles take
turns, so a change in the machine's load hits both alike), timing each
``step`` with ``perf_counter_ns``. Timing a replay instead of the trial
itself keeps the simulator's caches and the simulated person's work out of
the figures, and lets two versions of the controller be timed on the same
observations: ``--save`` writes them (a pickle of this script's own
recording; load only files you wrote) and ``--load`` replays them instead of
simulating; ``--model`` pins the controller's model (the packaged one by
default, which ``handoverkit learn fluid`` may have replaced meanwhile).

Printed per role: the median and p99 of every tick, and of the ticks after
the "go" cue (the controller's own work: before it, it holds its pose while
it calibrates), each the median over the rounds with the range of the rounds
in brackets. Simulating the two trials takes some 10 s, the replays a few
seconds. Set OPENBLAS_NUM_THREADS=1 (done here) as the control process does;
``HANDOVERKIT_JIT=0`` times the numpy references. On a shared machine the
figures move with its load: compare runs made one after the other.
"""

from __future__ import annotations

import argparse
import copy
import os
import pickle
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from handoverkit import jit
from handoverkit.controllers import ControllerContext, make_controller
from handoverkit.party import Command, Observation, Party
from handoverkit.runner import build_world
from handoverkit.scenario import ScenarioConfig

SCENARIOS = {"giver": "r2h", "receiver": "h2r"}
"""The trial that records each role's observations."""


@dataclass
class Recording:
    """What a robot controller received in one trial, enough to build it again."""

    scenario: str
    controller: str
    seed: int
    context: ControllerContext
    controller_params: dict[str, Any]
    reset_obs: Observation | None = None
    observations: list[Observation] = field(default_factory=list)


class _Recorder:
    """A robot wrapper that keeps a copy of each observation (the sensors reuse arrays)."""

    def __init__(self, inner: Party, recording: Recording) -> None:
        self.inner, self.recording = inner, recording
        self.role = inner.role
        self.name = getattr(inner, "name", type(inner).__name__)

    def reset(self, obs: Observation) -> None:
        self.recording.reset_obs = copy.deepcopy(obs)
        self.inner.reset(obs)

    def step(self, obs: Observation) -> Command:
        self.recording.observations.append(copy.deepcopy(obs))
        return self.inner.step(obs)


def record(scenario: str, controller: str, seed: int, params: dict[str, Any]) -> Recording:
    """Simulate one trial and return its robot's observations."""
    config = ScenarioConfig(
        scenario=scenario, controller=controller, seed=seed, controller_params=params
    )
    recordings: list[Recording] = []

    def wrap(robot: Party) -> Party:
        ctx = robot.context  # type: ignore[attr-defined]
        rec = Recording(scenario, controller, seed, ctx, dict(config.controller_params))
        recordings.append(rec)
        return _Recorder(robot, rec)

    build_world(config, robot_wrapper=wrap).run()
    (rec,) = recordings
    return rec


def replay_us(rec: Recording, params: dict[str, Any]) -> tuple[np.ndarray, int]:
    """Each ``step``'s time, us, on a fresh controller; and the index of the "go" tick."""
    ctrl = make_controller(rec.controller, rec.context, {**rec.controller_params, **params})
    assert rec.reset_obs is not None
    ctrl.reset(copy.deepcopy(rec.reset_obs))
    step, clock = ctrl.step, time.perf_counter_ns
    out = np.empty(len(rec.observations))
    for i, obs in enumerate(rec.observations):
        t0 = clock()
        step(obs)
        out[i] = clock() - t0
    go = next((i for i, o in enumerate(rec.observations) if "go" in o.cues), 0)
    return out * 1e-3, go


def _cell(values: list[float]) -> str:
    return f"{statistics.median(values):7.1f} [{min(values):5.1f}-{max(values):5.1f}]"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of both trials (default 0)")
    ap.add_argument("--rounds", type=int, default=5, help="replays per role (default 5)")
    ap.add_argument("--controller", default="fluid", help="controller to time (default fluid)")
    ap.add_argument("--roles", nargs="+", choices=sorted(SCENARIOS), default=["giver", "receiver"])
    ap.add_argument("--model", help="the fluid controller's model file (default: the packaged one)")
    io = ap.add_mutually_exclusive_group()
    io.add_argument("--save", type=Path, help="write the recorded observations to this file")
    io.add_argument("--load", type=Path, help="replay observations written by --save")
    args = ap.parse_args()
    params = {"model": args.model} if args.model else {}
    t0 = time.perf_counter()
    if args.load:
        with args.load.open("rb") as f:
            recordings: dict[str, Recording] = pickle.load(f)
        missing = [r for r in args.roles if r not in recordings]
        if missing:
            sys.exit(f"{args.load}: no recording for {missing}")
    else:
        recordings = {
            role: record(SCENARIOS[role], args.controller, args.seed, params) for role in args.roles
        }
        if args.save:
            with args.save.open("wb") as f:
                pickle.dump(recordings, f, protocol=pickle.HIGHEST_PROTOCOL)
    t_sim = time.perf_counter() - t0
    jit.warm_up()
    stats: dict[str, dict[str, list[float]]] = {
        role: {"all_med": [], "all_p99": [], "go_med": [], "go_p99": []} for role in args.roles
    }
    for _ in range(args.rounds):
        for role in args.roles:
            us, go = replay_us(recordings[role], params)
            s = stats[role]
            s["all_med"].append(float(np.median(us)))
            s["all_p99"].append(float(np.percentile(us, 99)))
            s["go_med"].append(float(np.median(us[go:])))
            s["go_p99"].append(float(np.percentile(us[go:], 99)))
    print(
        f"{args.controller} step, us (median over {args.rounds} replays [range]); "
        f"{'compiled kernels' if jit.ENABLED else jit.REASON}; "
        f"Python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs"
    )
    heads = ("median", "p99", "median after go", "p99 after go")
    print(f"{'role':9s} {'trial':10s} {'ticks':>6s} " + " ".join(f"{h:>19s}" for h in heads))
    for role in args.roles:
        rec, s = recordings[role], stats[role]
        print(
            f"{role:9s} {rec.scenario + ' s' + str(rec.seed):10s} {len(rec.observations):6d} "
            f"{_cell(s['all_med'])} {_cell(s['all_p99'])} {_cell(s['go_med'])} "
            f"{_cell(s['go_p99'])}"
        )
    print(f"({t_sim:.1f} s to {'load' if args.load else 'simulate'}, "
          f"{time.perf_counter() - t0 - t_sim:.1f} s to replay)")  # fmt: skip


if __name__ == "__main__":
    main()
