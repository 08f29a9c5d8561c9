"""Run one trial from a config: the library call behind ``handoverkit run``.

:func:`run` builds a :class:`~handoverkit.scenario.ScenarioConfig` (defaults,
then a TOML file, then flags), runs the scenario, scores it with
:func:`handoverkit.metrics.compute_metrics` and writes the outputs:

* ``metrics.json``: the metrics object (atomic write);
* ``trial.mcap``: every signal of every tick with ROS 2 schemas (Foxglove);
* ``timeline.png``: load share, internal force, speeds and grip over time;
* ``trial.mp4`` with ``video=True`` where an OpenGL context is available.

Random streams: the trial seed is split with ``numpy.random.SeedSequence``
into independent streams for the people's parameters and the sensors, so
changing a sensor's noise does not change the partner (:func:`build_world`).
"""

from __future__ import annotations

import dataclasses
import json
import re
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from handoverkit.config import load_toml, replace_from_dict
from handoverkit.errors import ConfigError, MissingFileError, OutputError
from handoverkit.party import Role
from handoverkit.scenario import SCENARIOS, ScenarioConfig
from handoverkit.trial import Trial

if TYPE_CHECKING:
    from handoverkit.party import Party
    from handoverkit.sim.world import World


@dataclass(frozen=True)
class RunOptions:
    """How to run: scenario name, config sources and outputs."""

    scenario: str = "r2h"
    config_path: Path | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    out_dir: Path | None = None
    video: bool = False
    progress: bool = True


@dataclass
class RunResult:
    """A finished run: its config, trial, metrics and the files written."""

    config: ScenarioConfig
    trial: Trial | None
    metrics: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def build_config(options: RunOptions) -> ScenarioConfig:
    """Defaults, then the TOML file, then the flags (later wins)."""
    if options.scenario not in SCENARIOS:
        raise ConfigError(
            f"scenario: unknown {options.scenario!r}; valid scenarios are {sorted(SCENARIOS)}"
        )
    config = ScenarioConfig(scenario=options.scenario)
    if options.config_path is not None:
        table = load_toml(options.config_path)
        table.pop("scenario", None)  # the command line names the scenario
        config = replace_from_dict(config, table, where=str(options.config_path))
    if options.overrides:
        config = replace_from_dict(config, options.overrides, where="command line")
    return config


def registries() -> dict[str, dict[str, str]]:
    """Every registered scenario, controller, object and human profile, with a line each."""
    from handoverkit.controllers import CONTROLLERS
    from handoverkit.human.profiles import HUMAN_PROFILES
    from handoverkit.objects import OBJECTS

    def first_line(obj: Any) -> str:
        doc = str(getattr(obj, "description", None) or getattr(obj, "__doc__", None) or "")
        line = doc.strip().splitlines()[0] if doc.strip() else ""
        return re.split(r";\s|\.\s(?=[A-Z])", line)[0].strip()

    return {
        "scenarios": dict(SCENARIOS),
        "controllers": {name: first_line(c) for name, c in CONTROLLERS.items()},
        "objects": {name: first_line(o) for name, o in OBJECTS.items()},
        "profiles": {name: first_line(p) for name, p in HUMAN_PROFILES.items()},
    }


def _prepare_out(out_dir: Path | None) -> Path | None:
    if out_dir is None:
        return None
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise MissingFileError(f"--out {str(out_dir)!r} exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out_dir):
            pass  # the folder takes files: fail now, not after the trial
    except OSError as exc:
        raise OutputError(
            f"--out {str(out_dir)!r}: cannot write there ({exc.strerror or exc}); "
            "choose a folder you can write to"
        ) from None
    return out_dir


def write_json_atomic(obj: Any, path: Path) -> Path:
    """Write ``obj`` as JSON so that an interrupted run leaves the old file or none."""
    from handoverkit.recording import atomic_write

    text = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"
    with atomic_write(path) as fh:
        fh.write(text.encode())
    return path


def run(options: RunOptions) -> RunResult:
    """Run one trial as described by ``options``; see the module docstring."""
    config = build_config(options)
    out_dir = _prepare_out(options.out_dir)
    result = _run_world(config, out_dir, options)
    if out_dir is not None:
        result.files["metrics"] = write_json_atomic(result.metrics, out_dir / "metrics.json")
    return result


def build_world(
    config: ScenarioConfig,
    robot_wrapper: Callable[[Party], Party] | None = None,
) -> World:
    """The world of one trial of ``config``, ready to :meth:`~World.run`.

    Builds the object, samples the simulated people from the trial's seed,
    assembles the scene of the pairing and one party per body: the
    registered robot controller for each robot (both arms in ``r2r``), a
    :class:`~handoverkit.human.behaviour.SimulatedHuman` for each person.

    Random streams: ``SeedSequence(seed).spawn(3)`` gives the person of
    ``r2h``/``h2r`` (and the receiving person of ``h2h``), the sensors, and the
    giving person of ``h2h``, so changing a sensor's noise does not change the
    partner, and r2h and h2r with one seed face the same person.

    Args:
        config: the scenario.
        robot_wrapper: optional function applied to each robot controller (to
            compose behaviour around a registered controller, or to inject a
            fault in a test).
    """
    from handoverkit.controllers import ControllerContext, check_scenario, make_controller
    from handoverkit.human.behaviour import SimulatedHuman
    from handoverkit.human.profiles import sample_human
    from handoverkit.objects import get_object, objects_from_tables
    from handoverkit.scenario import facing_human
    from handoverkit.sim import world as sim_world
    from handoverkit.sim.bodies import RobotBody
    from handoverkit.sim.scene import build_scene

    if config.pairing.robots:
        check_scenario(config.controller, config.scenario)
    extra = objects_from_tables(config.objects) if config.objects else None
    obj = get_object(config.object, extra)
    seq_human, seq_sensors, seq_human_b = np.random.SeedSequence(config.seed).spawn(3)
    pairing = config.pairing
    humans = {}
    for name in pairing.humans:
        role = pairing.role_of(name)
        seq = seq_human_b if name == "human_b" else seq_human
        params = sample_human(config.human_profile, np.random.default_rng(seq), role)
        if config.shelf and role is Role.RECEIVER:
            # It asked for an object the robot first picks from the shelf: it reaches
            # once it sees it coming (HumanParams.offer_wait_m), not for the shelf.
            params = dataclasses.replace(params, offer_wait_m=SHELF_OFFER_WAIT_M)
        if config.human:
            params = replace_from_dict(params, config.human, where="human")
        humans[name] = facing_human(params) if name == "human_b" else params
    # The simulated object; the parties are told about obj (a robustness check may
    # make the real one heavier or more slippery than that).
    sim_obj = obj.scaled(mass=config.object_mass_scale, friction=config.object_friction_scale)
    spec = config.scene_spec(sim_obj, humans)
    scene = build_scene(spec)
    parties: dict[str, Party] = {}
    controllers: dict[str, str] = {}
    for name, kind in pairing.bodies:
        role = pairing.role_of(name)
        if kind == "human":
            parties[name] = SimulatedHuman(humans[name], role, obj=obj)
            continue
        rc = config.robot_config(name)
        body = scene.bodies[name]
        assert isinstance(body, RobotBody)
        context = ControllerContext(
            role=role,
            object=obj,
            hand=body.hand,
            dt_s=float(scene.model.opt.timestep),
            start_pos=np.asarray(rc.start_pos, dtype=float),
            start_quat=np.asarray(rc.start_quat, dtype=float),
            retract_pos=np.asarray(rc.retract_pos, dtype=float),
            t_go_s=config.t_go_s,
            shelf_tcp=spec.shelf_tcp(name),  # None without a shelf
            camera=getattr(spec.body(name), "camera", None),  # its eye-in-hand camera, if any
        )
        robot = make_controller(config.controller, context, config.controller_params)
        parties[name] = robot_wrapper(robot) if robot_wrapper is not None else robot
        controllers[name] = config.controller
    meta = {
        "seed": config.seed,
        "scenario": config.scenario,
        "controller": config.controller if controllers else None,
        "object": config.object,
        "human_profile": config.human_profile if humans else None,
        "object_inertia_com": np.asarray(sim_obj.inertia_com).tolist(),
        "config": _config_meta(config),
    }
    return sim_world.World(
        scene, parties, np.random.default_rng(seq_sensors), timing=config.timing, meta=meta
    )


def _eps_vs(config: ScenarioConfig) -> float:
    """The visual servo's accuracy ``eps_vs`` the haptic-fsm ran with, m."""
    from handoverkit.config import replace_from_dict
    from handoverkit.controllers.haptic_fsm import HapticFsmParams

    params = replace_from_dict(
        HapticFsmParams(), config.controller_params, where="controller_params"
    )
    return float(params.vision.servo.eps_vs)


def _run_world(config: ScenarioConfig, out_dir: Path | None, options: RunOptions) -> RunResult:
    from handoverkit.metrics import compute_metrics

    world = build_world(config)
    scene = world.scene
    res = world.run(progress=options.progress)
    metrics = compute_metrics(res.trial)
    result = RunResult(config=config, trial=res.trial, metrics=metrics, notes=list(res.notes))
    if out_dir is not None:
        from handoverkit.plots import plot_timeline
        from handoverkit.recording import write_trial

        result.files["mcap"] = write_trial(res.trial, out_dir / "trial.mcap")
        result.files["timeline"] = plot_timeline(res.trial, out_dir / "timeline.png", metrics)
        tactile = [r for r in ("giver", "receiver") if f"/{r}/finger/wrench" in res.trial]
        if tactile and config.controller == "haptic-fsm":
            # Seed 004 Fig. 8-9: the fingertips, the grasp force, the haptic cues, the state.
            from handoverkit.plots import plot_haptic

            result.files["haptic"] = plot_haptic(res.trial, out_dir / "haptic.png", tactile[0])
        servoed = [r for r in ("receiver", "giver") if f"/{r}/signal/vs_error_m" in res.trial]
        if servoed:
            # Seed 004 Fig. 6: the feature error and the servo's two velocity parts.
            from handoverkit.plots import plot_visual_servo

            eps = _eps_vs(config)
            result.files["visual_servo"] = plot_visual_servo(
                res.trial, out_dir / "visual_servo.png", servoed[0], eps_vs_m=eps
            )
        if options.video:
            from handoverkit.sim.bodies import RobotBody
            from handoverkit.sim.render import render_video

            cams = [
                b.camera_name
                for b in scene.bodies.values()
                if isinstance(b, RobotBody) and b.camera_name is not None
            ]
            inset = cams[0] if cams else None  # the eye-in-hand view in the corner
            path, note = render_video(scene, res.frames, out_dir / "trial.mp4", inset_camera=inset)
            if path is not None:
                result.files["video"] = path
            if note:
                result.notes.append(note)
        for name, path in result.files.items():
            result.notes.append(f"wrote {name}: {path}")
    return result


def _config_meta(config: ScenarioConfig) -> str:
    from handoverkit.config import to_dict

    return json.dumps(to_dict(config), default=str)


SHELF_OFFER_WAIT_M = 0.05
"""How far a person taking from a shelf (r2h, ``shelf``) sees the object move before reaching, m."""


def shelf_placements(records: Sequence[Mapping[str, Any]]) -> dict[str, tuple[int, int]]:
    """Per controller, ``(placed, trials)``: finished trials that had the object placed on a shelf.

    Counts the bench records (``controller``, ``status``, ``metrics``) whose
    metrics have a ``placed_on_shelf`` that is not ``None`` (h2r with a
    shelf); controllers with none are left out, so a bench without a shelf
    gives ``{}``.
    """
    out: dict[str, tuple[int, int]] = {}
    for r in records:
        m = r.get("metrics") if r.get("status") == "ok" else None
        placed = m.get("placed_on_shelf") if isinstance(m, Mapping) else None
        if placed is None:
            continue
        k, n = out.get(str(r["controller"]), (0, 0))
        out[str(r["controller"])] = (k + (placed is True), n + 1)
    return out


def summary_table(result: RunResult) -> Any:
    """A rich table of the run's metrics."""
    from rich.table import Table

    m = result.metrics
    title = f"handoverkit run {m.get('scenario', result.config.scenario)}"
    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in m.items():
        if isinstance(value, float):
            text = f"{value:.4g}"
        elif value is None:
            text = "-"
        else:
            text = str(value)
        table.add_row(key, text)
    return table


__all__ = [
    "SERVED_HAND",
    "RunOptions",
    "RunResult",
    "build_config",
    "build_world",
    "registries",
    "run",
    "serve_world",
    "shelf_placements",
    "summary_table",
]


SERVED_HAND = "franka"
"""The hand of a world served over libfranka (:func:`serve_world`): the Franka Hand."""


def serve_world(
    config: Any,
    host: str = "127.0.0.1",
    *,
    tracker_to: tuple[str, int] | None = None,
    linger_s: float = 30.0,
    connect_timeout_s: float = 120.0,
    on_ready: Callable[[str], None] | None = None,
    progress: bool = False,
) -> Any:
    """One trial of ``config`` (r2h or h2r), its robot driven over libfranka (:mod:`~.sim.serve`).

    Args:
        config: the :class:`~handoverkit.scenario.ScenarioConfig` (its
            ``controller`` is not used: the client is the controller; its
            robot's hand is :data:`SERVED_HAND`, the Franka Hand, which
            libfranka's gripper protocol drives).
        host: the address to serve on (ports 1337 and 1338).
        tracker_to: where to send the partner's tracked hand (``(host, port)``).
        linger_s: after the trial, how long to wait for the client to finish.
        connect_timeout_s: how long to wait for a client.
        on_ready: called with the served host once the server listens.
        progress: show a progress bar.

    Returns:
        The :class:`~handoverkit.sim.world.WorldResult` (its trial scored as any other).

    Raises:
        ConfigError: another scenario than r2h or h2r.
        NotAvailableError: franky-sim is not installed.
        TimeoutError: no client, or a client that stopped answering.
    """
    from handoverkit import jit
    from handoverkit.hardware.tracker import PoseSender
    from handoverkit.sim.bodies import RobotBody
    from handoverkit.sim.scene import RobotBodySpec
    from handoverkit.sim.serve import RemoteController, make_server

    roles = {"r2h": Role.GIVER, "h2r": Role.RECEIVER}
    if config.scenario not in roles:
        raise ConfigError(f"serve: serves r2h or h2r (one robot), got {config.scenario!r}")
    # libfranka's gripper is the Franka Hand: the client's controller knows it as
    # that (RobotController's default), whatever hand the simulation uses.
    config = dataclasses.replace(config, robot=dataclasses.replace(config.robot, hand=SERVED_HAND))
    sender = None if tracker_to is None else PoseSender(*tracker_to)
    remote = RemoteController(
        roles[config.scenario],
        connect_timeout_s=connect_timeout_s,
        tracker_send=None if sender is None else (lambda p, q: sender.send(p, q)),
    )
    world = build_world(config, robot_wrapper=lambda party: remote)
    (name,) = [n for n, b in world.scene.bodies.items() if isinstance(b, RobotBody)]
    body = world.scene.bodies[name]
    spec = world.scene.spec.body(name)
    assert isinstance(body, RobotBody) and isinstance(spec, RobotBodySpec)
    server, robot = make_server(body, spec.hand, spec.base_pos, spec.base_quat, host)
    remote.attach(server, robot)
    jit.warm_up(progress)  # before a client connects: the world starts at once then
    try:
        if on_ready is not None:
            on_ready(str(server.hostname))
        result = world.run(progress=progress)
        remote.linger(linger_s)
    finally:
        server.cleanup()
        if sender is not None:
            sender.close()
    result.trial.meta["served"] = {"host": host, "client_ticks": remote.client_ticks}
    result.trial.meta["controller"] = RemoteController.name  # not config.controller
    return result
