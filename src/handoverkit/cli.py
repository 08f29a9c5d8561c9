"""The ``handoverkit`` command: a thin map onto the configs of the Python API.

Nothing is computed here: each subcommand builds a config, calls the library
and prints what it returns. Errors of the :class:`HandoverError` hierarchy
become a one-line message on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from handoverkit import __version__
from handoverkit.errors import ConfigError, HandoverError

# Threaded BLAS on 6x7 matrices is slower than single-threaded (DESIGN.md);
# set before numpy is imported by the library modules below.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

VISION_OBJECT = "box-large"
"""``run --vision``'s object unless --object names one (a bottle's label is curved)."""

VISION_TIMEOUT_S = 20.0
"""``run --vision``'s trial timeout without a --config (the servo converges at
``lambda`` = 0.8 1/s from 12 cm back: H2R takes 6-14 s against the mover)."""

EXIT_OK = 0
EXIT_ERROR = 2

_DESCRIPTION = """\
handoverkit: fluid object handovers between robots and people.

Run a simulated handover against a compliant simulated human and score it with
the field's metrics (load share, passing time, internal wrench); benchmark
controllers over many seeded trials; learn skills from demonstrations.
"""


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run one handover trial and print its metrics",
        description=(
            "Run one trial of SCENARIO in the MuJoCo world and print a summary table "
            "of its metrics. Pairings: 'r2h' (the robot gives to the simulated human), "
            "'h2r' (the human gives to the robot), 'r2r' (a dual-arm robot: the "
            "controller runs in both arms), 'h2h' (two simulated humans, no "
            "controller). With --out, writes DIR/metrics.json, DIR/trial.mcap (opens "
            "in Foxglove) and DIR/timeline.png."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "scenario", nargs="?", default="r2h", help="scenario name (see 'handoverkit list')"
    )
    p.add_argument(
        "--controller", default=None, help="robot controller name (see 'handoverkit list')"
    )
    p.add_argument(
        "--object", dest="object_name", default=None, help="object name from the registry"
    )
    p.add_argument("--seed", type=int, default=None, help="trial seed: same seed, same trial")
    p.add_argument("--human-profile", default=None, help="simulated human profile name")
    p.add_argument(
        "--shelf", action="store_true", default=None,
        help="r2h/h2r: a shelf beside the robot (r2h: the robot picks the object from it; "
        "h2r: it places it there after the handover)",
    )  # fmt: skip
    p.add_argument(
        "--vision", action="store_true", default=None,
        help="r2h/h2r: the robot gets an eye-in-hand RGB-D camera (seed 004 II-B; rendered "
        "with MUJOCO_GL=egl); haptic-fsm then starts on the person's hand sign and, in h2r, "
        "servoes onto the object's textured face (a box: default object box-large, and a "
        "20 s timeout without --config)",
    )  # fmt: skip
    p.add_argument(
        "--no-ekf", action="store_true",
        help="--vision: servo without the EKF on the object's velocity (seed 004 Fig. 6 baseline)",
    )  # fmt: skip
    p.add_argument("--config", type=Path, default=None, help="TOML file overriding any parameter")
    p.add_argument(
        "--model", type=Path, default=None,
        help="fluid: the learned model ('handoverkit learn fluid'; default: the packaged one)",
    )  # fmt: skip
    p.add_argument(
        "--out", type=Path, default=None, help="output folder for metrics, recording, plots"
    )
    p.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
    p.add_argument("--video", action="store_true", help="also render DIR/trial.mp4 (needs GL)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--robot", default=None, metavar="libfranka://HOST",
        help="r2h/h2r on a Franka FR3 (or franky-sim) through libfranka instead of the "
        "simulation; records DIR/trial.mcap (sensed signals) and DIR/stats.json",
    )  # fmt: skip
    p.add_argument(
        "--dry-run", action="store_true",
        help="--robot: run the controller on the live state but write zero torque",
    )  # fmt: skip
    p.add_argument("--seconds", type=float, default=10.0, help="--robot: how long to run, s")
    p.add_argument(
        "--realtime", choices=["ignore", "enforce"], default="ignore",
        help="--robot: libfranka's RealtimeConfig ('enforce' on a real-time kernel, as a "
        "real robot needs; 'ignore' where the kernel has no real-time support)",
    )  # fmt: skip
    p.add_argument(
        "--joint-limits", choices=["fr3", "panda"], default="fr3",
        help="--robot: the arm's joint limits for the safety stop ('panda': the simulated "
        "arm behind 'handoverkit serve')",
    )  # fmt: skip
    p.add_argument(
        "--ft", default=None, metavar="netft://HOST[:PORT]",
        help="--robot: the wrist wrench from an ATI Net F/T box (RDT over UDP) mounted in the "
        "stiffness frame K, instead of libfranka's estimate; needs --ft-calibration",
    )  # fmt: skip
    p.add_argument(
        "--tracker", default=None, metavar="udp://HOST:PORT",
        help="--robot: listen there for the partner's hand poses (robot base frame; the "
        "datagram is documented in handoverkit.hardware.tracker)",
    )  # fmt: skip
    p.add_argument(
        "--tracker-latency", type=float, default=0.01, metavar="S",
        help="--tracker: the tracker's capture-to-arrival delay, s",
    )  # fmt: skip
    p.add_argument(
        "--ft-calibration", type=Path, default=None, metavar="FILE",
        help="--ft: the box's netftapi2.xml (save it from http://HOST/netftapi2.xml)",
    )  # fmt: skip
    p.set_defaults(func=_cmd_run)


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="run many seeded trials per controller and compare their metrics",
        description=(
            "Run TRIALS trials of SCENARIO for each controller; trial i of every "
            "controller faces the same simulated partner (its seed derives from "
            "--seed and i, and 'handoverkit run SCENARIO --controller C --seed SEED' "
            "reproduces it). Prints a table per controller (success rate, failures by "
            "kind, mean, std and median of the main metrics over successful trials). "
            "With --out, writes DIR/bench.json after every finished trial (running the "
            "same command again resumes) and DIR/comparison.png (bars with error bars "
            "per metric and controller). 'bench r2r' without --controllers compares "
            "seed 001's policies instead (Table 2): demo, base, s1 and s2 (the learned "
            "policies shipped in the package, or --policy s1=FILE), with Fig. 5 and 7."
        ),
    )
    p.add_argument("scenario", help="scenario name (see 'handoverkit list')")
    p.add_argument(
        "--controllers",
        default=None,
        help=(
            "comma-separated controller names (default: threshold; 'none', the only one, "
            "for h2h; for r2r: the policies below)"
        ),
    )
    p.add_argument(
        "--policy", action="append", default=None, metavar="LABEL[=FILE]",
        help="r2r: a row of seed 001's Table 2 (default rows demo, base, s1, s2, with the "
        "packaged policies); LABEL=FILE runs that policy file (from 'learn r2r') as that row",
    )  # fmt: skip
    p.add_argument("--trials", type=int, default=20, help="trials per controller (default: 20)")
    p.add_argument("--seed", type=int, default=0, help="bench seed (default: 0)")
    p.add_argument(
        "--workers", type=int, default=None, help="parallel trials (default: the CPU count)"
    )
    p.add_argument(
        "--executor", choices=["process", "ray"], default="process",
        help="a local process pool (default), or a Ray cluster (needs handoverkit[distributed])",
    )  # fmt: skip
    p.add_argument(
        "--object", dest="object_name", default=None, help="object name from the registry"
    )
    p.add_argument("--human-profile", default=None, help="simulated human profile name")
    p.add_argument(
        "--shelf", action="store_true", default=None,
        help="r2h/h2r: a shelf beside the robot (r2h: the robot picks the object from it; "
        "h2r: it places it there after the handover)",
    )  # fmt: skip
    p.add_argument("--config", type=Path, default=None, help="TOML file overriding any parameter")
    p.add_argument("--out", type=Path, default=None, help="output folder (bench.json, figure)")
    p.add_argument("--json", action="store_true", help="print the aggregates as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_bench)


def _add_demos(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demos",
        help="record simulated human-human handover demonstrations (seed 000 IV)",
        description=(
            "Record TRIALS handovers between two simulated people, each pair drawn anew "
            "from its seed (derived from --seed and the trial index as in 'bench'; "
            "'handoverkit run h2h --object OBJECT --seed SEED' reproduces one), on a "
            "process pool. Writes DIR/demo-<index>.mcap per trial (every signal, plus the "
            "ground-truth load shares and internal wrench) and DIR/demos.json, the index "
            "(file, seed, direction, hold, success) rewritten after every finished trial: "
            "running the same command again skips the finished trials and records the "
            "rest. Failed handovers are kept but marked; learning uses the successful "
            "ones. The scene records one direction (+x) and the vertical hold only; see "
            "handoverkit.learning.demos for why."
        ),
    )
    p.add_argument(
        "--pairing", choices=["h2h"], default="h2h",
        help="who hands over: two simulated people (default: h2h)",
    )  # fmt: skip
    p.add_argument(
        "--object", dest="object_name", default="handle",
        help="object name from the registry (default: handle, seed 000's two-handle object)",
    )  # fmt: skip
    p.add_argument("--trials", type=int, default=25, help="trials to record (default: 25)")
    p.add_argument("--seed", type=int, default=0, help="recording seed (default: 0)")
    p.add_argument(
        "--workers", type=int, default=None, help="parallel trials (default: the CPU count)"
    )
    p.add_argument("--human-profile", default="nominal", help="profile both people are drawn from")
    p.add_argument("--config", type=Path, default=None, help="TOML file overriding any parameter")
    p.add_argument("--out", type=Path, required=True, help="output folder (files, demos.json)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_demos)


def _add_learn(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "learn",
        help="learn a skill: seed 001's r2r handover policy (PI^BB) or seed 000's fluid model",
        description=(
            "learn r2r: seed 001's dynamic robot-to-robot handover. The r2r-demo "
            "demonstration is fitted into the 41-number policy (DMPs, LWR stiffness, "
            "t_r, t_g, s_f) and improved by PI^BB (or CMA-ES) on simulated roll-outs "
            "scored by eq. 18; writes policy.json, learning.png, learning.json and a "
            "checkpoint after every update (the same command resumes). learn fluid: seed "
            "000's coupled dynamical systems (GMM/GMR, eq. 8-10) from the demonstrations "
            "of 'handoverkit demos'; every fifth demonstration is held out first to report "
            "the reproduction error, then the model is fitted on all and written as JSON "
            "with a figure beside it."
        ),
    )
    p.add_argument("method", choices=["r2r", "fluid"], help="what to learn")
    p.add_argument("--strategy", choices=["S1", "S2"], default="S1")
    p.add_argument("--optimiser", choices=["pibb", "cmaes"], default="pibb")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--object", dest="object_name", default="hammer")
    p.add_argument("--workers", type=int, default=None, help="parallel roll-outs (default: CPUs)")
    p.add_argument(
        "--executor", choices=["process", "ray"], default="process",
        help="roll-outs on a local process pool (default) or a Ray cluster "
        "(needs handoverkit[distributed])",
    )  # fmt: skip
    p.add_argument("--updates", type=int, default=20, help="N_max (seed 001 Table 1: 20)")
    p.add_argument(
        "--sigma-fraction", type=float, default=0.1,
        help="r2r: initial exploration per parameter over its box width (default: 0.1)",
    )  # fmt: skip
    p.add_argument("--rollouts", type=int, default=12, help="K (seed 001 Table 1: 12)")
    p.add_argument(
        "--demos", type=Path, default=None,
        help="fluid: the demonstrations' folder ('handoverkit demos --out DIR')",
    )  # fmt: skip
    p.add_argument(
        "--out", type=Path, required=True,
        help="output folder (fluid: a folder, or the model's .json file)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_learn)


def _add_list(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "list",
        help="list scenarios, controllers, objects and human profiles",
        description="List every registered scenario, controller, object and human profile.",
    )
    p.add_argument(
        "what",
        nargs="?",
        default="all",
        choices=["all", "scenarios", "controllers", "objects", "profiles"],
    )
    p.set_defaults(func=_cmd_list)


def _add_serve(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="serve the simulated handover world over the libfranka protocol",
        description=(
            "Run one simulated r2h or h2r trial (the MuJoCo world, the simulated person, "
            "every sensor) whose robot is driven by a libfranka client on HOST (ports 1337 "
            "and 1338), in lockstep: 'handoverkit run r2h --robot libfranka://HOST "
            "--joint-limits panda' or any FR3 program. The partner's tracked hand goes to "
            "--tracker-to as the UDP pose datagram of handoverkit.hardware.tracker. Writes "
            "DIR/trial.mcap and DIR/metrics.json when the trial ends (needs franky-sim)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", choices=["r2h", "h2r"], help="the pairing served")
    p.add_argument("--host", default="127.0.0.1", help="the address to serve on")
    p.add_argument("--object", dest="object_name", default=None, help="object name")
    p.add_argument("--seed", type=int, default=None, help="trial seed")
    p.add_argument("--human-profile", default=None, help="simulated human profile name")
    p.add_argument("--timeout", type=float, default=None, help="trial timeout, s")
    p.add_argument(
        "--tracker-to", default=None, metavar="HOST:PORT",
        help="send the partner's tracked hand there (the client's --tracker)",
    )  # fmt: skip
    p.add_argument("--out", type=Path, default=None, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_serve)


def _cmd_serve(args: argparse.Namespace) -> int:
    from handoverkit.metrics import compute_metrics
    from handoverkit.runner import RunOptions, build_config, serve_world, write_json_atomic

    overrides = {
        "object": args.object_name,
        "seed": args.seed,
        "human_profile": args.human_profile,
        "timeout_s": args.timeout,
    }
    config = build_config(
        RunOptions(
            scenario=args.scenario,
            overrides={k: v for k, v in overrides.items() if v is not None},
        )
    )
    tracker_to = None
    if args.tracker_to is not None:
        host, _, port = args.tracker_to.rpartition(":")
        if not host or not port.isdigit():
            raise ConfigError(f"--tracker-to: expected HOST:PORT, got {args.tracker_to!r}")
        tracker_to = (host, int(port))
    res = serve_world(
        config,
        args.host,
        tracker_to=tracker_to,
        on_ready=lambda h: print(f"serving {args.scenario} on libfranka://{h}", flush=True),
        progress=not args.quiet,
    )
    metrics = compute_metrics(res.trial)
    if args.out is not None:
        from handoverkit.recording import write_trial

        args.out.mkdir(parents=True, exist_ok=True)
        write_trial(res.trial, args.out / "trial.mcap")
        write_json_atomic(metrics, args.out / "metrics.json")
    summary = ("success", "failure", "passing_time_s", "total_time_s")
    print(json.dumps({k: metrics.get(k) for k in summary}))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``handoverkit`` command."""
    parser = argparse.ArgumentParser(
        prog="handoverkit",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"handoverkit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="{run,serve,bench,demos,learn,list}")
    _add_run(sub)
    _add_serve(sub)
    _add_bench(sub)
    _add_demos(sub)
    _add_learn(sub)
    _add_list(sub)
    return parser


def _cmd_run(args: argparse.Namespace) -> int:
    if args.robot is not None:
        return _run_on_robot(args)
    for flag, value in (("--ft", args.ft), ("--ft-calibration", args.ft_calibration),
                        ("--tracker", args.tracker)):  # fmt: skip
        if value is not None:
            raise ConfigError(f"{flag}: only with --robot (a real sensor)")
    from handoverkit.runner import RunOptions, run, summary_table

    controller_params: dict[str, Any] = {}
    if args.model is not None:
        controller_params["model"] = str(args.model)
    if args.no_ekf:
        if not args.vision:
            raise ConfigError("--no-ekf: only with --vision (it turns off the servo's EKF)")
        controller_params["vision"] = {"use_ekf": False}
    object_name = args.object_name
    if args.vision and object_name is None:
        object_name = VISION_OBJECT  # a textured planar face to servo on
    overrides = {
        "controller": args.controller,
        "object": object_name,
        "seed": args.seed,
        "human_profile": args.human_profile,
        "shelf": args.shelf,
        "vision": args.vision,
        "controller_params": controller_params or None,
    }
    if args.vision and args.config is None:
        overrides["timeout_s"] = VISION_TIMEOUT_S
    options = RunOptions(
        scenario=args.scenario,
        config_path=args.config,
        overrides={k: v for k, v in overrides.items() if v is not None},
        out_dir=args.out,
        video=args.video,
        progress=not (args.quiet or args.json),
    )
    result = run(options)
    if args.json:
        print(json.dumps(result.metrics, indent=2, sort_keys=True, allow_nan=False))
    else:
        from rich.console import Console

        console = Console()
        console.print(summary_table(result))
        for note in result.notes:
            console.print(note, markup=False, highlight=False)  # notes are plain text
    return EXIT_OK


def _run_on_robot(args: argparse.Namespace) -> int:
    """``run --robot libfranka://HOST``: the controller on a real robot (hardware.franka)."""
    from handoverkit.hardware.franka import (
        FrankaParams,
        RobotController,
        parse_robot_url,
        run_franka,
    )
    from handoverkit.party import Role
    from handoverkit.recording import write_trial

    host = parse_robot_url(args.robot)
    roles = {"r2h": Role.GIVER, "h2r": Role.RECEIVER}
    if args.scenario not in roles:
        raise ConfigError(
            f"--robot: runs r2h or h2r (the robot gives or receives), got {args.scenario!r}"
        )
    for flag, value in (("--seed", args.seed), ("--human-profile", args.human_profile),
                        ("--shelf", args.shelf), ("--config", args.config),
                        ("--vision", args.vision)):  # fmt: skip
        if value is not None:
            raise ConfigError(f"--robot: {flag} belongs to the simulation")
    party = RobotController(
        args.controller or "threshold",
        roles[args.scenario],
        object_name=args.object_name or "bottle",
        params=None if args.model is None else {"model": str(args.model)},
    )
    if (args.ft is None) != (args.ft_calibration is None):
        raise ConfigError("--ft and --ft-calibration: give both (the box and its calibration)")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as stack:
        wrench_source = None
        if args.ft is not None:
            from handoverkit.hardware.ft import (
                NetFTSource,
                load_netft_calibration,
                parse_netft_url,
            )

            ft_host, ft_port = parse_netft_url(args.ft)
            calibration = load_netft_calibration(args.ft_calibration)
            wrench_source = stack.enter_context(
                NetFTSource.from_calibration(ft_host, calibration, port=ft_port)
            )
        partner_source = None
        if args.tracker is not None:
            from handoverkit.hardware.tracker import UdpPoseSource, parse_tracker_url

            tr_host, tr_port = parse_tracker_url(args.tracker)
            partner_source = stack.enter_context(
                UdpPoseSource(tr_host, tr_port, latency_s=args.tracker_latency)
            )
        run = run_franka(
            party,
            host,
            params=FrankaParams(
                dry_run=args.dry_run, joint_limits=args.joint_limits, realtime=args.realtime
            ),
            duration_s=args.seconds,
            wrench_source=wrench_source,
            partner_source=partner_source,
        )
    if args.out is not None:
        write_trial(run.trial, args.out / "trial.mcap")
        (args.out / "stats.json").write_text(json.dumps(run.stats, indent=2, sort_keys=True))
    if args.json:
        print(json.dumps(run.stats, indent=2, sort_keys=True))
    else:
        for key in sorted(run.stats):
            print(f"{key:34s} {run.stats[key]}")
    return EXIT_OK if not str(run.stats["stopped_by"]).startswith("exception") else EXIT_ERROR


def _cmd_bench(args: argparse.Namespace) -> int:
    from handoverkit.bench import BenchConfig, run_bench, summary_tables
    from handoverkit.learning.compare import POLICY_ROWS, parse_policy_choices, table2
    from handoverkit.runner import shelf_placements

    overrides = {
        "object": args.object_name,
        "human_profile": args.human_profile,
        "shelf": args.shelf,
    }
    controllers = tuple(c.strip() for c in (args.controllers or "").split(",") if c.strip())
    policies: dict[str, str | None] = {}
    if args.scenario == "r2r" and not controllers:
        policies = dict.fromkeys(POLICY_ROWS)
        policies.update(parse_policy_choices(args.policy or ()))
    elif args.policy:
        raise ConfigError("--policy: policies are compared in 'bench r2r' without --controllers")
    config = BenchConfig(
        scenario=args.scenario,
        controllers=controllers,
        policies=policies,
        trials=args.trials,
        seed=args.seed,
        workers=args.workers,
        executor=args.executor,
        config_path=args.config,
        overrides={k: v for k, v in overrides.items() if v is not None},
        out_dir=args.out,
    )
    try:
        result = run_bench(config, progress=not (args.quiet or args.json))
    except KeyboardInterrupt:
        if args.out is not None:
            print(
                f"handoverkit: {args.out / 'bench.json'} keeps the finished trials; "
                "run the same command again to resume",
                file=sys.stderr,
            )
        raise
    if args.json:
        print(json.dumps(result.aggregates, indent=2, sort_keys=True, allow_nan=False))
        return EXIT_OK
    from rich.console import Console

    console = Console()
    tables = [table2(result.aggregates)] if config.policies else summary_tables(result)
    for table in tables:
        console.print(table)
    for name, (placed, n) in shelf_placements(result.trials).items():
        console.print(f"{name}: placed on the shelf in {placed}/{n} trials")
    if result.resumed:
        console.print(f"resumed {result.resumed} finished trials, ran {result.ran}")
    for name, path in result.files.items():
        console.print(f"wrote {name}: {path}")
    return EXIT_OK


def _cmd_demos(args: argparse.Namespace) -> int:
    from handoverkit.learning.demos import DemoConfig, record_demos

    config = DemoConfig(
        out_dir=args.out,
        pairing=args.pairing,
        object=args.object_name,
        trials=args.trials,
        seed=args.seed,
        workers=args.workers,
        human_profile=args.human_profile,
        config_path=args.config,
    )
    try:
        result = record_demos(config, progress=not (args.quiet or args.json))
    except KeyboardInterrupt:
        print(
            f"handoverkit: {args.out / 'demos.json'} keeps the finished trials; "
            "run the same command again to resume",
            file=sys.stderr,
        )
        raise
    summary = result.summary
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True, allow_nan=False))
        return EXIT_OK
    from rich.console import Console

    console = Console()
    failures = ", ".join(f"{k} {v}" for k, v in summary["failures"].items() if v)
    console.print(
        f"demos {config.pairing} ({config.object}): {summary['successes']}/{summary['recorded']} "
        f"handovers succeeded" + (f"; failed: {failures}" if failures else ""),
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    if result.resumed:
        console.print(f"resumed {result.resumed} finished trials, ran {result.ran}")
    console.print(f"wrote index: {result.path}", markup=False, highlight=False, soft_wrap=True)
    return EXIT_OK


def _cmd_learn(args: argparse.Namespace) -> int:
    if args.method == "fluid":
        return _learn_fluid(args)
    from rich.console import Console

    from handoverkit.learning.handover import LearnConfig, learn

    config = LearnConfig(
        strategy=args.strategy,
        optimiser=args.optimiser,
        seed=args.seed,
        object=args.object_name,
        workers=args.workers,
        executor=args.executor,
        max_updates=args.updates,
        n_rollouts=args.rollouts,
        n_reused=min(2, max(args.rollouts - 1, 0)),
        sigma_fraction=args.sigma_fraction,
    )
    result = learn(config, args.out, progress=not args.quiet)
    console = Console()
    for h in result.history:
        best = h.get("best_new_rollout") or {}
        console.print(
            f"update {h['update']:2d}: cost min {h['cost_min']:.4f} median {h['cost_median']:.4f}"
            f" max {h['cost_max']:.4f}"
            + (f"  best: t_r {best.get('t_r_s')}, t_g {best.get('t_g_s')}" if best else ""),
            markup=False,
            highlight=False,
        )
    state = "converged" if result.converged else "not converged"
    console.print(f"{state} after {result.n_updates} updates; best cost {result.cost_best:.4f}")
    for name, path in result.files.items():
        console.print(f"wrote {name}: {path}")
    return EXIT_OK


def _learn_fluid(args: argparse.Namespace) -> int:
    """``learn fluid``: seed 000's coupled dynamical systems from a folder of demonstrations."""
    from rich.console import Console

    from handoverkit.learning.demos import load_demos, process
    from handoverkit.learning.fluid import fit_fluid_model, holdout_error, learn_fluid
    from handoverkit.motion.cds import load_fluid_model

    if args.demos is None:
        raise ConfigError(
            "learn fluid: --demos DIR is required (a folder recorded by 'handoverkit demos', "
            "or with a demos.json index)"
        )
    out = Path(args.out)
    if out.suffix != ".json":  # a folder: the model goes inside it
        out.mkdir(parents=True, exist_ok=True)
        out = out / "model.json"
    console = Console(stderr=True)
    if not args.quiet:
        console.print(
            f"reading the demonstrations in {args.demos} ...", markup=False, soft_wrap=True
        )
    demos = [process(raw) for raw in load_demos(args.demos)]
    if not demos:
        raise ConfigError(f"learn fluid: {args.demos} holds no successful demonstration")
    held = demos[4::5]  # every fifth, held out of a first fit to measure the reproduction
    report = None
    if held and len(demos) > len(held):
        kept = [d for i, d in enumerate(demos) if i % 5 != 4]
        report = holdout_error(fit_fluid_model(kept, seed=args.seed), held)
    path = learn_fluid(demos, out, seed=args.seed, progress=not args.quiet)
    out_console = Console()
    out_console.print(f"learned from {len(demos)} demonstrations", markup=False)
    if report is not None:
        summary = ", ".join(f"{k} {v:.4g}" for k, v in report.summary().items())
        out_console.print(
            f"held out {len(held)} (fitted on the other {len(demos) - len(held)}): {summary}",
            markup=False, highlight=False,
        )  # fmt: skip
    load_fluid_model(path)  # the file reads back
    out_console.print(f"wrote model: {path}", markup=False, soft_wrap=True)
    out_console.print(f"wrote figure: {path.with_suffix('.png')}", markup=False, soft_wrap=True)
    return EXIT_OK


def _cmd_list(args: argparse.Namespace) -> int:
    from rich.console import Console

    from handoverkit.runner import registries

    console = Console()
    for title, entries in registries().items():
        if args.what not in ("all", title):
            continue
        console.print(f"[bold]{title}[/bold]")
        for name, doc in entries.items():
            console.print(f"  {name:<16} {doc}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``handoverkit`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_ERROR
    try:
        return int(args.func(args))
    except HandoverError as exc:
        print(f"handoverkit: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("handoverkit: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
