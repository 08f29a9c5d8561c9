"""The libfranka backend's 1 kHz loop on loopback: rate, lost cycles, compute, latency.

    python benchmarks/bench_franka.py [--seconds 5] [--controller hold|threshold|fluid] [--served]

Starts franky-sim (a MuJoCo FR3 behind libfranka's protocol) on 127.0.0.1,
then runs :func:`handoverkit.hardware.franka.run_franka` for ``--seconds`` of
robot time with either a party that holds its start pose 3 cm higher
(``hold``) or a named controller as a giver with no partner in sight
(``threshold``, ``fluid``: it holds, calibrates and waits; the loop's cost
with a real controller's ``step``). With ``--served`` the robot is
``handoverkit serve r2h`` instead (the simulated handover world in lockstep,
on 127.0.0.2, seed 0) and the controller (``threshold`` unless named) hands
the bottle over to the simulated person, its tracked hand coming over UDP.
Prints what the issue asks the bench to report:

* the loop rate (cycles per wall second; franky-sim steps its physics in
  the same cycle, so on a small machine it runs below 1 kHz of wall time),
* lost cycles: libfranka's ``control_command_success_rate`` (its minimum)
  and the cycles whose ``readOnce`` period was longer than 1 ms,
* the client's own share of each cycle, from ``readOnce`` returning to
  ``writeOnce`` (observation, ``step``, impedance law, recording): median,
  p99 and the cycles over 1 ms (deadline misses),
* the command-to-state latency: from ``writeOnce`` to the ``readOnce``
  whose state's ``tau_J_d`` shows the command
  (:class:`~handoverkit.hardware.franka.CommandEcho`), in wall time and in
  cycles.

franky-sim never reports a lost command (its success rate is always 1), so
only the period and the compute time measure anything here; on a real FR3
the same fields come from the robot. Needs ``pip install "handoverkit[franka]"
franky-sim``.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from handoverkit.hardware.franka import (
    FrankaParams,
    RobotController,
    franky_sim_server,
    run_franka,
)
from handoverkit.party import Command, Role


class Hold:
    """Holds its start pose plus 3 cm up."""

    role = Role.GIVER

    def reset(self, obs):
        self.p, self.q = obs.p_world_ee + np.array([0.0, 0.0, 0.03]), obs.q_world_ee.copy()

    def step(self, obs):
        k = np.array([600.0, 600.0, 600.0, 30.0, 30.0, 30.0])
        return Command(self.p, self.q, stiffness=k, phase="hold")


def _served(controller: str, seconds: float) -> dict:
    """``controller`` as the giver across ``handoverkit serve r2h`` (seed 0): the loop's stats."""
    from handoverkit.hardware.tracker import UdpPoseSource

    host = "127.0.0.2"
    with UdpPoseSource("127.0.0.1", 0) as tracker:
        serve = [sys.executable, "-m", "handoverkit.cli", "serve", "r2h", "--host", host,
                 "--seed", "0", "--quiet", "--tracker-to", f"127.0.0.1:{tracker.port}"]  # fmt: skip
        server = subprocess.Popen(serve, stdout=subprocess.PIPE, text=True)
        try:
            line = server.stdout.readline()  # type: ignore[union-attr]
            if not line.startswith("serving"):
                raise SystemExit(f"handoverkit serve did not start: {line!r}")
            party = RobotController(controller, Role.GIVER)
            run = run_franka(
                party, host, params=FrankaParams(joint_limits="panda"), duration_s=seconds,
                partner_source=tracker,
            )  # fmt: skip
            out, _ = server.communicate(timeout=120)
        finally:
            server.kill()
    print(f"  the served trial      {out.strip().splitlines()[-1]}")
    return run.stats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--controller", choices=("hold", "threshold", "fluid"), default="hold")
    ap.add_argument("--served", action="store_true", help="against handoverkit serve r2h")
    args = ap.parse_args()
    name = "threshold" if args.served and args.controller == "hold" else args.controller
    print(f"libfranka loop on {'handoverkit serve r2h' if args.served else 'franky-sim'}, "
          f"{name}; {platform.machine()}, {os.cpu_count()} CPUs")  # fmt: skip
    if args.served:
        s = _served(name, args.seconds)
    else:
        party = Hold() if name == "hold" else RobotController(name, Role.GIVER)
        with franky_sim_server() as host:
            run = run_franka(
                party, host, params=FrankaParams(gripper=False), duration_s=args.seconds,
                go_at_s=None,
            )  # fmt: skip
        s = run.stats
    print(f"  stopped by            {s['stopped_by']}")
    print(f"  cycles                {s['cycles']} in {s['wall_time_s']:.2f} s wall "
          f"({s['robot_time_s']:.2f} s robot time)")  # fmt: skip
    print(f"  loop rate             {s['loop_rate_hz']:.0f} Hz")
    print(f"  success rate (min)    {s['control_command_success_rate_min']:.3f}")
    print(f"  late cycles (>1 ms)   {s['late_cycles']}")
    print(f"  client compute        median {s['cycle_compute_us_median']:.0f} us, "
          f"p99 {s['cycle_compute_us_p99']:.0f} us, {s['deadline_misses']} over 1 ms")  # fmt: skip
    if "commands_echoed" in s:
        print(f"  command to state      median {s['command_to_state_us_median']:.0f} us, "
              f"p99 {s['command_to_state_us_p99']:.0f} us, "
              f"{s['command_to_state_cycles_median']:.0f} cycles (median), "
              f"{s['commands_echoed']} commands seen")  # fmt: skip


if __name__ == "__main__":
    main()
