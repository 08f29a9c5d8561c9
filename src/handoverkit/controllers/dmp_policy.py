"""Seed 001's handover policy run by one arm: a Cartesian DMP, LWR stiffness, timed hand actions.

Seed 001 (sections 2.1-2.4 and 3.2) executes a robot-to-robot handover as,
per arm, a Cartesian DMP (eq. 5-11) tracked by variable impedance control
(eq. 2-4) with the diagonal stiffness ``[K_p x3, K_o x3](t)`` of two LWR
profiles (eq. 12-15), while the hands act at fixed times: the receiver grasps
at ``t_r``, the giver releases at ``t_g``; the whole motion runs ``s_f`` times
faster than the demonstration. :class:`HandoverPolicy` holds those pieces
for both arms (the giver is seed 001's right arm, the receiver its left);
:class:`DMPPolicyController` is the :class:`~handoverkit.party.Party` one arm
runs (registered as ``dmp-policy``, ``r2r`` only). The policy's vector form,
its bounds, the strategies S1/S2 and the fit to the demonstration are in
:mod:`handoverkit.learning.policy`, which re-exports the classes here.

Conventions of a policy (fixed here, relied on by the learning side):

- ``t_r_s`` and ``t_g_s`` are seconds of execution after the ``"go"`` cue, in
  wall-clock time of the run: they do **not** scale with ``s_f`` (seed 001
  learns them alongside ``s_f``; :func:`handoverkit.learning.policy.with_speed`
  scales them for an accelerated demonstration).
- The LWR input is the DMP's normalised time ``x = t / tau`` with ``tau =
  T_demo / s_f``, so the stiffness profile is stretched with the motion;
  ``x`` is clamped into each profile's domain (``[0, 1]`` for a fitted
  policy), so after the motion ends the profile holds its end value.
- Damping is left to the impedance law (``Command.damping = None``): critical
  damping from the commanded stiffness and the arm's task inertia, so
  ``D_C(t)`` follows ``K_C(t)`` (eq. 2 with time-varying gains).

Why the policy lives beside its controller: the controller must load it (the
packaged default and a ``policy`` file named in ``controller_params``), and
``handoverkit.learning`` runs roll-outs through the runner, which builds
controllers; a controller importing ``learning`` would close that loop.

The per-tick work is one :meth:`CartesianDMP.step_into` and one
:meth:`~handoverkit.motion.lwr.StiffnessEvaluator.diagonal_into` (a numba
kernel each, about 1 us; with ``compiled=False`` their references, plain
floats: about 10-20 us and 2 x 2 us) and the :class:`Command`, whose arrays
view one new buffer per tick (nothing a command holds is reused later).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from handoverkit.controllers.context import ControllerContext
from handoverkit.errors import (
    ConfigError,
    FileFormatError,
    InputError,
    MissingFileError,
    OutputError,
)
from handoverkit.motion.dmp import CartesianDMP, CartesianDMPParams
from handoverkit.motion.lwr import LwrModel, StiffnessEvaluator, StiffnessProfiles, lwr_value
from handoverkit.party import Command, Observation, Role

__all__ = [
    "DEFAULT_POLICY_FILE",
    "POLICY_FORMAT",
    "ArmPolicy",
    "DMPPolicyController",
    "DMPPolicyParams",
    "HandoverPolicy",
    "default_policy",
    "load_policy",
    "save_policy",
]

POLICY_FORMAT = "handoverkit/handover-policy"
"""The ``format`` tag of a policy JSON file (with ``version`` :data:`POLICY_VERSION`)."""

POLICY_VERSION = 1

DEFAULT_POLICY_FILE = "r2r_demo_policy.json"
"""The packaged policy under ``handoverkit/data/``: seed 001's initial policy, fitted to
the simulated demonstration (``r2r-demo``, hammer, seed 0) by
:func:`handoverkit.learning.policy.policy_from_demonstration`."""


# --------------------------------------------------------------------------- the policy


@dataclass(frozen=True, eq=False)
class ArmPolicy:
    """What one arm executes: its DMP and its stiffness profiles (seed 001 sec. 3.2).

    Attributes:
        dmp: the Cartesian DMP (shape weights fitted to the demonstration; the
            goal is a policy parameter).
        stiffness: ``K_p`` (N/m) and ``K_o`` (N m/rad) over the normalised time ``t / tau``.
    """

    dmp: CartesianDMPParams
    stiffness: StiffnessProfiles

    def __post_init__(self) -> None:
        if not isinstance(self.dmp, CartesianDMPParams):
            raise ConfigError(
                f"ArmPolicy.dmp: expected CartesianDMPParams, got {type(self.dmp).__name__}"
            )
        if not isinstance(self.stiffness, StiffnessProfiles):
            raise ConfigError(
                "ArmPolicy.stiffness: expected StiffnessProfiles, got "
                f"{type(self.stiffness).__name__}"
            )

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and floats (JSON-friendly; no pickle)."""
        return {
            "dmp": self.dmp.to_dict(),
            "stiffness": {
                "k_p": _lwr_to_dict(self.stiffness.k_p),
                "k_o": _lwr_to_dict(self.stiffness.k_o),
            },
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ArmPolicy:
        """Inverse of :meth:`to_dict`; raises ConfigError or InputError on bad content."""
        _check_keys("ArmPolicy", data, ("dmp", "stiffness"))
        stiff = data["stiffness"]
        _check_keys("ArmPolicy.stiffness", stiff, ("k_p", "k_o"))
        return cls(
            dmp=CartesianDMPParams.from_dict(data["dmp"]),
            stiffness=StiffnessProfiles(
                k_p=_lwr_from_dict("k_p", stiff["k_p"]), k_o=_lwr_from_dict("k_o", stiff["k_o"])
            ),
        )


@dataclass(frozen=True, eq=False)
class HandoverPolicy:
    """Seed 001's handover policy for both arms (sec. 2.4, 3.2): the decoded ``xi``.

    Attributes:
        giver: the giving (right) arm's DMP and stiffness.
        receiver: the receiving (left) arm's DMP and stiffness.
        t_r_s: the receiver closes its hand this long after "go", s (Table 1 demo: 6.834).
        t_g_s: the giver opens its hand this long after "go", s (Table 1 demo: 7.639).
        s_f: speed factor: both DMPs run with ``tau = T_demo / s_f`` (demo: 1).
    """

    giver: ArmPolicy
    receiver: ArmPolicy
    t_r_s: float  # s after "go"
    t_g_s: float  # s after "go"
    s_f: float = 1.0  # 1

    def __post_init__(self) -> None:
        for name in ("giver", "receiver"):
            if not isinstance(getattr(self, name), ArmPolicy):
                raise ConfigError(
                    f"HandoverPolicy.{name}: expected an ArmPolicy, "
                    f"got {type(getattr(self, name)).__name__}"
                )
        for name in ("t_r_s", "t_g_s", "s_f"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"HandoverPolicy.{name}: expected a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.t_r_s < 0.0 or self.t_g_s < 0.0:
            raise ConfigError(
                "HandoverPolicy: t_r_s and t_g_s are seconds after 'go', expected >= 0, got "
                f"{self.t_r_s!r} and {self.t_g_s!r}"
            )
        if self.s_f <= 0.0:
            raise ConfigError(f"HandoverPolicy.s_f: expected > 0, got {self.s_f!r}")

    def arm(self, role: Role) -> ArmPolicy:
        """The arm of ``role``: the giver's or the receiver's."""
        return self.giver if Role.parse(role) is Role.GIVER else self.receiver

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and floats, tagged with :data:`POLICY_FORMAT` (JSON-friendly)."""
        return {
            "format": POLICY_FORMAT,
            "version": POLICY_VERSION,
            "giver": self.giver.to_dict(),
            "receiver": self.receiver.to_dict(),
            "t_r_s": self.t_r_s,
            "t_g_s": self.t_g_s,
            "s_f": self.s_f,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HandoverPolicy:
        """Inverse of :meth:`to_dict`.

        Raises:
            ConfigError: missing or unknown keys, another format or version, bad values.
            InputError: arrays of the wrong shape or not finite.
        """
        keys = ("format", "version", "giver", "receiver", "t_r_s", "t_g_s", "s_f")
        _check_keys("HandoverPolicy", data, keys)
        if data["format"] != POLICY_FORMAT or data["version"] != POLICY_VERSION:
            raise ConfigError(
                f"HandoverPolicy.from_dict: expected format {POLICY_FORMAT!r} version "
                f"{POLICY_VERSION}, got {data['format']!r} version {data['version']!r}"
            )
        return cls(
            giver=ArmPolicy.from_dict(data["giver"]),
            receiver=ArmPolicy.from_dict(data["receiver"]),
            t_r_s=data["t_r_s"],
            t_g_s=data["t_g_s"],
            s_f=data["s_f"],
        )


def _check_keys(owner: str, data: object, required: tuple[str, ...]) -> None:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{owner}.from_dict: expected a mapping, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    unknown = sorted(set(data) - set(required))
    if missing or unknown:
        raise ConfigError(
            f"{owner}.from_dict: expected keys {list(required)}; "
            f"missing {missing}, unknown {unknown}"
        )


_LWR_KEYS = ("centres", "widths", "slopes", "offsets", "domain")


def _lwr_to_dict(model: LwrModel) -> dict[str, list[float]]:
    return {k: list(getattr(model, k)) for k in _LWR_KEYS}


def _lwr_from_dict(name: str, data: object) -> LwrModel:
    _check_keys(f"ArmPolicy.stiffness.{name}", data, _LWR_KEYS)
    assert isinstance(data, Mapping)
    return LwrModel(**{k: tuple(data[k]) for k in _LWR_KEYS})


# --------------------------------------------------------------------------- files


def save_policy(policy: HandoverPolicy, path: str | os.PathLike[str]) -> Path:
    """Write ``policy`` as JSON so that the file appears complete or not at all.

    The text goes to a temporary file in the same folder, is flushed and
    fsynced, and replaces ``path`` with :func:`os.replace`; on any error the
    temporary file is removed and ``path`` keeps its old content (or stays absent).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        MissingFileError: the folder of ``path`` does not exist.
        OutputError: the file cannot be written there.
    """
    if not isinstance(policy, HandoverPolicy):
        raise ConfigError(f"save_policy: expected a HandoverPolicy, got {type(policy).__name__}")
    target = Path(path)
    if not target.parent.is_dir():
        raise MissingFileError(
            f"save_policy: cannot write {str(target)!r}: folder {str(target.parent)!r} "
            "does not exist"
        )
    text = json.dumps(policy.to_dict(), indent=1, allow_nan=False) + "\n"
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OutputError(f"save_policy: cannot write in {str(target.parent)!r}: {exc}") from None
    try:
        mask = os.umask(0)  # mkstemp makes the file 0600; give it the usual mode
        os.umask(mask)
        with contextlib.suppress(OSError, AttributeError):
            os.fchmod(fd, 0o666 & ~mask)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"save_policy: cannot write {str(target)!r}: {exc}") from exc
        raise
    return target


def load_policy(path: str | os.PathLike[str]) -> HandoverPolicy:
    """Read a policy written by :func:`save_policy`.

    Raises:
        MissingFileError: no file at ``path``.
        FileFormatError: not JSON, or not a valid policy (the message says what and where).
    """
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"load_policy: no policy file {str(p)!r}")
    return _policy_from_text(p.read_text(encoding="utf-8"), str(p))


def _policy_from_text(text: str, where: str) -> HandoverPolicy:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{where}: not a JSON policy file ({exc})") from None
    try:
        return HandoverPolicy.from_dict(data)
    except (ConfigError, InputError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{where}: not a valid handover policy: {exc}") from None


@functools.cache
def default_policy() -> HandoverPolicy:
    """The packaged demonstration policy (:data:`DEFAULT_POLICY_FILE`), read once."""
    res = resources.files("handoverkit").joinpath("data", DEFAULT_POLICY_FILE)
    try:
        text = res.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissingFileError(
            f"the packaged policy handoverkit/data/{DEFAULT_POLICY_FILE} is missing from "
            "this installation"
        ) from None
    return _policy_from_text(text, f"handoverkit/data/{DEFAULT_POLICY_FILE}")


# --------------------------------------------------------------------------- the controller


@dataclass(frozen=True)
class DMPPolicyParams:
    """Settings of :class:`DMPPolicyController` (``controller_params`` of ``dmp-policy``).

    Attributes:
        policy: path of a policy JSON file (:func:`save_policy`); ``None``: the
            packaged demonstration policy (:func:`default_policy`).
        grip_force_N: grip force of a closed hand, N (as ``r2r-demo``).
    """

    policy: str | None = None  # path; None: the packaged default
    grip_force_N: float = 20.0  # N

    def __post_init__(self) -> None:
        if self.policy is not None:
            if not isinstance(self.policy, str | os.PathLike) or not str(self.policy):
                raise ConfigError(
                    f"DMPPolicyParams.policy: expected a path to a policy JSON file, "
                    f"got {self.policy!r}"
                )
            object.__setattr__(self, "policy", os.fspath(self.policy))
        g = self.grip_force_N
        if (
            isinstance(g, bool)
            or not isinstance(g, int | float)
            or not (math.isfinite(g) and g > 0)
        ):
            raise ConfigError(f"DMPPolicyParams.grip_force_N: expected a number > 0, got {g!r}")

    def load_policy(self) -> HandoverPolicy:
        """The policy these settings name.

        Raises:
            ConfigError: the file is missing or is not a valid policy.
        """
        try:
            return default_policy() if self.policy is None else load_policy(self.policy)
        except (MissingFileError, FileFormatError) as exc:
            raise ConfigError(f"controller_params.policy: {exc}") from None


class DMPPolicyController:
    """One arm of seed 001's dual-arm handover, running a :class:`HandoverPolicy`.

    - Before ``"go"``: holds its start pose (the position at :meth:`reset`, the
      context's start orientation), the giver gripping the object, the
      receiver's hand open; phase ``wait``.
    - After ``"go"``: steps its arm's :class:`~handoverkit.motion.dmp.CartesianDMP`
      (speed ``s_f``) to the run's clock, from the held pose; commands the DMP's
      pose and twist with stiffness ``[K_p x3, K_o x3]`` of the LWR profiles at
      ``t / tau`` and damping left to the law (critical); phase ``move``, or
      ``hold`` once ``t >= tau``.
    - The receiver closes its hand at ``t_r`` (phase ``grasp``), the giver opens
      its hand at ``t_g`` (phase ``release``); times in s after "go", acted on at
      the tick nearest to them.

    Args:
        context: what the arm knows before the trial; ``context.role`` picks the arm.
        policy: the policy (both arms; see :func:`default_policy`).
        params: grip force (and the policy file the registry loaded ``policy`` from).
        compiled: step the DMP and evaluate the stiffness with numba kernels
            (``None``: :data:`handoverkit.jit.ENABLED`); ``False`` runs their
            references. Both give the same commands, to round-off.
    """

    name = "dmp-policy"

    def __init__(
        self,
        context: ControllerContext,
        policy: HandoverPolicy,
        params: DMPPolicyParams | None = None,
        *,
        compiled: bool | None = None,
    ) -> None:
        if not isinstance(policy, HandoverPolicy):
            raise ConfigError(
                f"DMPPolicyController.policy: expected a HandoverPolicy, got "
                f"{type(policy).__name__}"
            )
        self.context = context
        self.policy = policy
        self.params = params or DMPPolicyParams()
        self.role = context.role
        self._giver = self.role is Role.GIVER
        arm = policy.arm(self.role)
        self._dmp = CartesianDMP(arm.dmp, speed=policy.s_f, compiled=compiled)
        self._stiffness = StiffnessEvaluator(arm.stiffness, compiled=compiled)
        self._k_p_model = arm.stiffness.k_p
        self._k_o_model = arm.stiffness.k_o
        self._t_hand = policy.t_g_s if self._giver else policy.t_r_s
        self._half_dt = 0.5 * float(context.dt_s)
        self._grip = float(self.params.grip_force_N)
        self._zero6 = np.zeros(6)
        self._zero6.flags.writeable = False
        self._q_start = np.array(context.start_quat, dtype=float)
        self._q_start /= np.linalg.norm(self._q_start)
        self._p_start = np.array(context.start_pos, dtype=float)
        self._t_go: float | None = None
        self.phase = "wait"

    def reset(self, obs: Observation) -> None:
        """Start a trial where the arm is (its position; the context's start orientation)."""
        self._p_start = np.array(obs.p_world_ee, dtype=float)
        self._p_start.flags.writeable = False  # shared by the commands before "go"
        self._t_go = None
        self.phase = "wait"

    def stiffness_at(self, x: float) -> tuple[float, float]:
        """``(K_p, K_o)`` of this arm's profiles at normalised time ``x = t / tau``."""
        return lwr_value(self._k_p_model, x), lwr_value(self._k_o_model, x)

    def step(self, obs: Observation) -> Command:
        """The DMP's pose and twist with the profile's stiffness; the hand on its schedule."""
        dmp = self._dmp
        stiffness = np.empty(6)  # new each tick: a command may be kept after the tick
        if self._t_go is None:
            if "go" not in obs.cues:
                self._stiffness.diagonal_into(0.0, stiffness)
                self.phase = "wait"
                return Command(
                    p_world_target=self._p_start,
                    q_world_target=self._q_start,
                    twist_target=self._zero6,
                    stiffness=stiffness,
                    wrench_ff=self._zero6,
                    grip_force_N=self._grip if self._giver else 0.0,
                    phase="wait",
                )
            self._t_go = obs.t_s
            dmp.reset(np.concatenate([self._p_start, self._q_start]))
        t = obs.t_s - self._t_go
        lag = t - dmp.time_s
        motion = np.empty(13)  # [pose (7); twist (6)], new each tick; the command views it
        if lag > self._half_dt:
            dmp.step_into(lag, motion)
        else:
            dmp.pose_twist_into(motion)
        x = dmp.time_s / dmp.tau_s
        k_p, k_o = self._stiffness.diagonal_into(x, stiffness)
        acted = t >= self._t_hand - self._half_dt
        if self._giver:
            grip = 0.0 if acted else self._grip
            phase = "release" if acted else ("move" if x < 1.0 else "hold")
        else:
            grip = self._grip if acted else 0.0
            phase = "grasp" if acted else ("move" if x < 1.0 else "hold")
        self.phase = phase
        return Command(
            p_world_target=motion[:3],
            q_world_target=motion[3:7],
            twist_target=motion[7:],
            stiffness=stiffness,
            wrench_ff=self._zero6,
            grip_force_N=grip,
            phase=phase,
            signals={"k_p": k_p, "k_o": k_o},
        )
