"""Hand-gesture cues seen by the robot's eye-in-hand camera (seed 004 III, Fig. 4).

In seed 004 the person starts a handover with a hand sign shown to the
robot's eye-in-hand camera: *turn left* asks for the H2R handover, *turn
right* for the R2H one. The signs are recognised by MediaPipe's Gesture
Recognizer (through a ROS package); the robot starts the matching state
machine and takes the hand's location at that moment as the handover
location. Both sources here implement
:class:`~handoverkit.perception.cues.CueSource` and return a
:class:`~handoverkit.perception.cues.Cue` once per trial:

- :class:`GestureMap`: which recognised sign names start which handover.
- :class:`EyeInHandCamera`: where the camera sits on the hand, its pinhole
  model and range, and whether a world point is in its view.
- :class:`VisibleScriptedGestureSource`: the simulated person shows a sign at
  a chosen time; it is recognised only while the partner's tracked hand is in
  the camera's view, after it has been seen for ``recognition_s``.
- :class:`MediaPipeGestureSource`: an adapter of a MediaPipe
  ``GestureRecognizer`` (or anything with the same ``recognize`` method and
  result shape) on the observation's camera frames, with a score threshold
  and a debounce over consecutive frames.

MediaPipe is optional and is imported only by
:meth:`MediaPipeGestureSource.from_model`. Its model (a ``.task`` file) does
not ship with handoverkit and is never downloaded at run time: the user
supplies it. MediaPipe's canned model knows ``None``, ``Closed_Fist``,
``Open_Palm``, ``Pointing_Up``, ``Thumb_Down``, ``Thumb_Up``, ``Victory`` and
``ILoveYou``; the seed's *turn left* / *turn right* signs need a model trained
for them, or a :class:`GestureMap` onto canned names
(``GestureMap({"Thumb_Up": "h2r", "Thumb_Down": "r2h"})``).
"""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Protocol, SupportsFloat, TypeGuard

import numpy as np

from handoverkit.errors import ConfigError, FileFormatError, MissingFileError, NotAvailableError
from handoverkit.party import CameraFrame, Observation
from handoverkit.perception.cues import Cue, CueKind
from handoverkit.perception.homography import CameraIntrinsics
from handoverkit.spatial import check_unit_quat, quat_conj, quat_mul, rotate

__all__ = [
    "DEFAULT_SIGNS",
    "EyeInHandCamera",
    "GestureMap",
    "GestureRecognizerLike",
    "MediaPipeGestureSource",
    "VisibleScriptedGestureSource",
    "normalize_sign",
]

_INSTALL_HINT = "pip install mediapipe"

DEFAULT_SIGNS: Mapping[str, CueKind] = MappingProxyType(
    {"turn left": CueKind.H2R, "turn right": CueKind.R2H}
)
"""Seed 004 III, Fig. 4: *turn left* starts the H2R handover, *turn right* the R2H one."""


def _is_real(x: object) -> TypeGuard[SupportsFloat]:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _check_real(owner: str, name: str, value: object, *, low: float, unit: str) -> float:
    """``value`` as a float; :class:`ConfigError` unless it is a number ``>= low`` (not NaN)."""
    if not (_is_real(value) and not math.isnan(float(value)) and float(value) >= low):
        raise ConfigError(f"{owner}.{name}: expected a number >= {low} ({unit}), got {value!r}")
    return float(value)


# --------------------------------------------------------------------------- sign names


def normalize_sign(name: str) -> str:
    """The form sign names are compared in: lower case, ``_``/``-`` as spaces, spaces collapsed.

    ``"Turn_Left"``, ``"turn-left"`` and ``" turn  left "`` all become ``"turn left"``;
    MediaPipe's ``"Thumb_Up"`` becomes ``"thumb up"``.
    """
    return " ".join(re.sub(r"[_\-]", " ", name).lower().split())


@dataclass(frozen=True, slots=True)
class GestureMap:
    """Which recognised sign names start which handover (seed 004 III, Fig. 4).

    Names are matched after :func:`normalize_sign`, so the ROS package's
    ``"turn left"`` and a model's ``"Turn_Left"`` are the same sign, as are
    MediaPipe's canned ``"Thumb_Up"`` and ``"thumb up"``.

    Attributes:
        signs: sign name -> :class:`CueKind` (or its value, ``"h2r"``/``"r2h"``).
            Default :data:`DEFAULT_SIGNS`. Stored normalised and read-only.

    Raises:
        ConfigError: no signs, an empty (or non-string) name, an unknown kind,
            or two names that normalise alike but map to different kinds.
    """

    signs: Mapping[str, CueKind | str] = field(default_factory=lambda: dict(DEFAULT_SIGNS))

    def __post_init__(self) -> None:
        if not isinstance(self.signs, Mapping) or len(self.signs) == 0:
            raise ConfigError(
                f"GestureMap.signs: expected a non-empty mapping of sign name -> cue kind, "
                f"got {self.signs!r}"
            )
        valid = [k.value for k in CueKind]
        out: dict[str, CueKind] = {}
        for name, kind in self.signs.items():
            if not isinstance(name, str) or not normalize_sign(name):
                raise ConfigError(f"GestureMap.signs: expected non-empty sign names, got {name!r}")
            try:
                k = CueKind(kind)
            except ValueError:
                raise ConfigError(
                    f"GestureMap.signs[{name!r}]: expected a CueKind or one of {valid}, "
                    f"got {kind!r}"
                ) from None
            key = normalize_sign(name)
            if key in out and out[key] is not k:
                raise ConfigError(
                    f"GestureMap.signs: {name!r} normalises to {key!r}, which is already "
                    f"mapped to {out[key].value!r}; got {k.value!r} too"
                )
            out[key] = k
        object.__setattr__(self, "signs", MappingProxyType(out))

    def __hash__(self) -> int:
        return hash(frozenset(self.signs.items()))

    def kind_of(self, name: str) -> CueKind | None:
        """The cue kind a recognised sign asks for, ``None`` if the sign is not mapped."""
        if not isinstance(name, str):
            return None
        kind = self.signs.get(normalize_sign(name))
        return None if kind is None else CueKind(kind)

    @property
    def names(self) -> tuple[str, ...]:
        """The mapped sign names, normalised."""
        return tuple(self.signs)


# --------------------------------------------------------------------------- camera


def _vec3(owner: str, name: str, value: object) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{owner}.{name}: expected a finite (3,) vector (m), got {value!r}")
    a.flags.writeable = False
    return a


@dataclass(frozen=True, slots=True, eq=False)
class EyeInHandCamera:
    """A camera mounted on the robot's hand (seed 004 Fig. 1: a RealSense on the gripper).

    Frames: the *TCP* frame is the end effector's (``Observation.p_world_ee``,
    ``q_world_ee``; its ``+z`` is the approach axis). The *camera* frame is
    OpenCV's (``z`` forward along the optical axis, ``x`` right, ``y`` down,
    as in :class:`~handoverkit.perception.homography.CameraIntrinsics`). The
    mounting gives the camera frame in the TCP frame: a point ``p_cam`` is at
    ``p_tcp = p_tcp_cam + rotate(q_tcp_cam, p_cam)``. The default mounting
    puts the camera at the TCP looking along the approach axis.

    Attributes:
        p_tcp_cam: camera origin in the TCP frame, ``(3,)``, m.
        q_tcp_cam: camera orientation in the TCP frame, ``(w, x, y, z)``, ``(4,)``.
        intrinsics: the pinhole model of its colour image.
        max_range_m: the farthest depth (along the optical axis) at which it
            recognises a hand, m.

    Raises:
        ConfigError: a non-finite position, a non-unit quaternion, intrinsics of
            the wrong type or a range that is not > 0.
    """

    p_tcp_cam: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m
    q_tcp_cam: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics.d435i_320x240)
    max_range_m: float = 1.5  # m; assumption: a hand sign at arm's length and a bit more

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_tcp_cam", _vec3("EyeInHandCamera", "p_tcp_cam", self.p_tcp_cam))
        try:
            q = np.array(check_unit_quat(self.q_tcp_cam, "q_tcp_cam"), dtype=float)
        except Exception:
            raise ConfigError(
                f"EyeInHandCamera.q_tcp_cam: expected a unit quaternion (w, x, y, z), "
                f"got {self.q_tcp_cam!r}"
            ) from None
        q.flags.writeable = False
        object.__setattr__(self, "q_tcp_cam", q)
        if not isinstance(self.intrinsics, CameraIntrinsics):
            raise ConfigError(
                f"EyeInHandCamera.intrinsics: expected a CameraIntrinsics, got {self.intrinsics!r}"
            )
        r = self.max_range_m
        if not (_is_real(r) and float(r) > 0 and not math.isnan(float(r))):
            raise ConfigError(f"EyeInHandCamera.max_range_m: expected a number > 0 (m), got {r!r}")

    def to_camera(
        self, point_world: np.ndarray, p_world_tcp: np.ndarray, q_world_tcp: np.ndarray
    ) -> np.ndarray:
        """A world point in the camera frame, given the TCP pose.

        ``p_cam = conj(q_world_cam) (point_world - p_world_cam)`` with
        ``q_world_cam = q_world_tcp q_tcp_cam`` and
        ``p_world_cam = p_world_tcp + rotate(q_world_tcp, p_tcp_cam)``.

        Args:
            point_world: ``(3,)`` point in the world frame, m.
            p_world_tcp: ``(3,)`` TCP position, m.
            q_world_tcp: TCP orientation ``(w, x, y, z)``, ``(4,)``, unit.

        Returns:
            ``(3,)`` the point in the camera frame, m.
        """
        p_world_cam = np.asarray(p_world_tcp, dtype=float) + rotate(q_world_tcp, self.p_tcp_cam)
        q_world_cam = quat_mul(q_world_tcp, self.q_tcp_cam)
        return rotate(quat_conj(q_world_cam), np.asarray(point_world, dtype=float) - p_world_cam)

    def sees(
        self, point_world: np.ndarray, p_world_tcp: np.ndarray, q_world_tcp: np.ndarray
    ) -> bool:
        """Whether a world point is in view: in front, within range, inside the image.

        The point's camera-frame depth ``z`` must satisfy ``0 < z <= max_range_m``
        and its pixel (:meth:`CameraIntrinsics.project`) must fall on the image,
        ``-0.5 <= u <= width - 0.5`` and ``-0.5 <= v <= height - 0.5`` (pixel
        centres at integers). Occlusion is not modelled.

        Args:
            point_world: ``(3,)`` point in the world frame, m.
            p_world_tcp: ``(3,)`` TCP position in the world, m.
            q_world_tcp: TCP orientation ``(w, x, y, z)``, ``(4,)``.

        Returns:
            ``False`` also when any input is missing or not finite (a sensor
            sample marked bad), never an error for those.
        """
        arrays = [np.asarray(a, dtype=float) for a in (point_world, p_world_tcp, q_world_tcp)]
        if [a.shape for a in arrays] != [(3,), (3,), (4,)] or not all(
            np.all(np.isfinite(a)) for a in arrays
        ):
            return False
        norm = float(np.linalg.norm(arrays[2]))
        if not abs(norm - 1.0) < 1e-3:
            return False
        p_cam = self.to_camera(arrays[0], arrays[1], arrays[2] / norm)
        z = float(p_cam[2])
        if not (0.0 < z <= self.max_range_m):
            return False
        u, v = self.intrinsics.project(p_cam).tolist()
        k = self.intrinsics
        return bool(-0.5 <= u <= k.width - 0.5 and -0.5 <= v <= k.height - 0.5)


# --------------------------------------------------------------------------- scripted


def _partner_hand(obs: Observation) -> np.ndarray | None:
    """The partner's tracked hand position, a copy, or ``None`` if missing or not finite."""
    if obs.partner is None:
        return None
    p = np.array(obs.partner.p_world, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        return None
    return p


class VisibleScriptedGestureSource:
    """A simulated person's hand sign, recognised only while the hand is in the camera's view.

    The person shows ``sign`` from ``show_at_s`` for ``show_for_s``. On each
    tick where the sign is shown *and* the partner's tracked hand
    (``obs.partner.p_world``) is in the view of ``camera`` at the robot's TCP
    pose (``obs.p_world_ee``, ``obs.q_world_ee``), the sign counts as seen;
    it is recognised once it has been seen continuously for ``recognition_s``
    (a tick out of view, or the end of the showing, restarts the count). The
    cue's kind is the sign's in ``gesture_map`` and its location is the hand's
    tracked position on the tick of recognition (seed 004 III: "the
    corresponding hand location is acquired"). One cue per trial; a sign never
    in view gives none.

    Args:
        sign: the sign shown; must be mapped in ``gesture_map``.
        camera: the robot's eye-in-hand camera.
        show_at_s: when the person starts showing the sign, s (trial time).
        show_for_s: how long it is shown, s (``math.inf``: until the trial ends).
        recognition_s: how long it must be seen continuously before it is
            recognised, s (assumption: 0.1 s, a few frames of a 30-60 Hz camera
            and the recogniser's latency).
        gesture_map: sign names -> kinds; default :data:`DEFAULT_SIGNS`.

    Raises:
        ConfigError: an unmapped sign or a negative or NaN time.
    """

    def __init__(
        self,
        sign: str,
        camera: EyeInHandCamera,
        *,
        show_at_s: float = 0.0,
        show_for_s: float = math.inf,
        recognition_s: float = 0.1,
        gesture_map: GestureMap | None = None,
    ) -> None:
        owner = "VisibleScriptedGestureSource"
        self.gesture_map = GestureMap() if gesture_map is None else gesture_map
        if not isinstance(self.gesture_map, GestureMap):
            raise ConfigError(f"{owner}.gesture_map: expected a GestureMap, got {gesture_map!r}")
        kind = self.gesture_map.kind_of(sign)
        if kind is None:
            raise ConfigError(
                f"{owner}.sign: expected one of the mapped signs {list(self.gesture_map.names)}, "
                f"got {sign!r}"
            )
        if not isinstance(camera, EyeInHandCamera):
            raise ConfigError(f"{owner}.camera: expected an EyeInHandCamera, got {camera!r}")
        self.sign = sign
        self.kind: CueKind = kind
        self.camera = camera
        self.show_at_s = _check_real(owner, "show_at_s", show_at_s, low=-math.inf, unit="s")
        if math.isinf(self.show_at_s):
            raise ConfigError(f"{owner}.show_at_s: expected a finite number (s), got {show_at_s!r}")
        self.show_for_s = _check_real(owner, "show_for_s", show_for_s, low=0.0, unit="s")
        self.recognition_s = _check_real(owner, "recognition_s", recognition_s, low=0.0, unit="s")
        if math.isinf(self.recognition_s):
            raise ConfigError(
                f"{owner}.recognition_s: expected a finite number >= 0 (s), got {recognition_s!r}"
            )
        self.reset()

    def reset(self) -> None:
        """Forget the cue given and how long the sign has been seen."""
        self._t_seen_since: float | None = None
        self._given = False

    def shown(self, t_s: float) -> bool:
        """Whether the person is showing the sign at ``t_s``."""
        return self.show_at_s - 1e-9 <= t_s < self.show_at_s + self.show_for_s - 1e-9

    def update(self, obs: Observation) -> Cue | None:
        """Return the cue on the tick the sign has been seen for ``recognition_s``, else None."""
        if self._given:
            return None
        p_hand = _partner_hand(obs)
        if (
            p_hand is None
            or not self.shown(obs.t_s)
            or not self.camera.sees(p_hand, obs.p_world_ee, obs.q_world_ee)
        ):
            self._t_seen_since = None
            return None
        if self._t_seen_since is None:
            self._t_seen_since = obs.t_s
        if obs.t_s - self._t_seen_since < self.recognition_s - 1e-9:
            return None
        self._given = True
        return Cue(self.kind, obs.t_s, p_hand)


# --------------------------------------------------------------------------- MediaPipe


class GestureRecognizerLike(Protocol):
    """What :class:`MediaPipeGestureSource` needs of a recogniser.

    ``recognize(image)`` takes an ``(h, w, 3)`` uint8 RGB frame and returns an
    object shaped like MediaPipe's ``GestureRecognizerResult``: ``gestures``, a
    list (one entry per detected hand) of lists of categories, each with
    ``category_name`` (str) and ``score`` (0..1); ``hand_landmarks`` optional.
    """

    def recognize(self, image: np.ndarray) -> Any: ...


class _MediaPipeImageRecognizer:
    """Wraps ``mediapipe.tasks.python.vision.GestureRecognizer`` to take numpy RGB frames."""

    def __init__(self, recognizer: Any, mp: Any) -> None:
        self._recognizer = recognizer
        self._mp = mp

    def recognize(self, image: np.ndarray) -> Any:
        frame = np.ascontiguousarray(image, dtype=np.uint8)
        mp_image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB, data=frame)
        return self._recognizer.recognize(mp_image)

    def close(self) -> None:
        self._recognizer.close()


def _top_category(categories: Any) -> tuple[str, float] | None:
    """The highest-scoring ``(category_name, score)`` of one hand, ``None`` if none is usable."""
    best: tuple[str, float] | None = None
    for c in categories or ():
        name = getattr(c, "category_name", None)
        score = getattr(c, "score", None)
        if not isinstance(name, str) or not _is_real(score) or math.isnan(float(score)):
            continue
        if best is None or float(score) > best[1]:
            best = (name, float(score))
    return best


class MediaPipeGestureSource:
    """Hand-sign cues from a MediaPipe Gesture Recognizer on the camera frames (seed 004 III).

    Each *new* frame (``obs.camera`` not the same object as the last one seen;
    the camera runs at 30-60 Hz against a 1 kHz loop, so most ticks repeat a
    frame) is passed once to ``recognizer.recognize``. For every hand in
    ``result.gestures`` the top category is taken if its score is at least
    ``min_score`` and its name is mapped in ``gesture_map``; of those, the
    highest-scoring is the frame's sign. The cue is given when the same sign
    (by normalised name) has been the frame's sign on ``min_frames``
    consecutive new frames; a frame with no accepted sign, another sign, or a
    recogniser exception restarts the count. The cue's location is the
    partner's tracked hand (``obs.partner``) on that tick, ``None`` when there
    is no usable track. One cue per trial.

    Args:
        recognizer: anything with ``recognize(image) -> result`` (see
            :class:`GestureRecognizerLike`); :meth:`from_model` builds
            MediaPipe's from a ``.task`` file.
        gesture_map: sign names -> kinds; default :data:`DEFAULT_SIGNS`.
        min_score: lowest accepted category score, in ``[0, 1]`` (MediaPipe's
            own default for the canned classifier is 0.5).
        min_frames: consecutive new frames showing the same sign, >= 1.

    Attributes:
        n_frames: new frames processed this trial.
        n_errors: frames on which the recogniser raised (counted as "no sign").
        last_error: the last such exception, or ``None``.
        last_sign: the sign (normalised) accepted on the last new frame, or ``None``.

    Raises:
        ConfigError: a recogniser without ``recognize``, or bad thresholds.
    """

    def __init__(
        self,
        recognizer: GestureRecognizerLike,
        *,
        gesture_map: GestureMap | None = None,
        min_score: float = 0.5,
        min_frames: int = 3,
    ) -> None:
        owner = "MediaPipeGestureSource"
        if not callable(getattr(recognizer, "recognize", None)):
            raise ConfigError(
                f"{owner}.recognizer: expected an object with a recognize(image) method, "
                f"got {recognizer!r}"
            )
        self.recognizer = recognizer
        self.gesture_map = GestureMap() if gesture_map is None else gesture_map
        if not isinstance(self.gesture_map, GestureMap):
            raise ConfigError(f"{owner}.gesture_map: expected a GestureMap, got {gesture_map!r}")
        if not (_is_real(min_score) and 0.0 <= float(min_score) <= 1.0):
            raise ConfigError(f"{owner}.min_score: expected a number in [0, 1], got {min_score!r}")
        self.min_score = float(min_score)
        if not (isinstance(min_frames, int | np.integer) and not isinstance(min_frames, bool)) or (
            min_frames < 1
        ):
            raise ConfigError(f"{owner}.min_frames: expected an integer >= 1, got {min_frames!r}")
        self.min_frames = int(min_frames)
        self.reset()

    @classmethod
    def from_model(
        cls,
        model_path: str | Path,
        *,
        gesture_map: GestureMap | None = None,
        min_score: float = 0.5,
        min_frames: int = 3,
        num_hands: int = 2,
    ) -> MediaPipeGestureSource:
        """Build MediaPipe's ``GestureRecognizer`` (image mode) from a user's ``.task`` model.

        The model does not ship with handoverkit and is not downloaded: pass
        the path of one you have (MediaPipe's canned ``gesture_recognizer.task``
        or a model trained with MediaPipe Model Maker for the seed's signs).

        Args:
            model_path: the ``.task`` model file.
            gesture_map, min_score, min_frames: as in the constructor.
            num_hands: most hands the recogniser detects per frame, >= 1.

        Raises:
            MissingFileError: ``model_path`` is not an existing file.
            NotAvailableError: mediapipe is not installed (``pip install mediapipe``).
            FileFormatError: MediaPipe could not build a recogniser from the file.
            ConfigError: bad ``num_hands`` (or thresholds).
        """
        if not (isinstance(num_hands, int) and not isinstance(num_hands, bool) and num_hands >= 1):
            raise ConfigError(
                f"MediaPipeGestureSource.from_model.num_hands: expected an integer >= 1, "
                f"got {num_hands!r}"
            )
        path = Path(model_path)
        if not path.is_file():
            raise MissingFileError(
                f"MediaPipeGestureSource.from_model: model file {str(path)!r} does not exist "
                f"(or is not a file); expected a MediaPipe gesture recognizer .task model, "
                f"which does not ship with handoverkit"
            )
        try:
            mp = importlib.import_module("mediapipe")
            tasks = importlib.import_module("mediapipe.tasks.python")
            vision = importlib.import_module("mediapipe.tasks.python.vision")
        except ImportError as exc:
            raise NotAvailableError(
                f"MediaPipeGestureSource.from_model needs mediapipe, which is not installed; "
                f"install it with: {_INSTALL_HINT}"
            ) from exc
        options = vision.GestureRecognizerOptions(
            base_options=tasks.BaseOptions(model_asset_path=str(path)),
            running_mode=vision.RunningMode.IMAGE,
            num_hands=num_hands,
        )
        try:
            recognizer = vision.GestureRecognizer.create_from_options(options)
        except (RuntimeError, ValueError) as exc:
            raise FileFormatError(
                f"MediaPipeGestureSource.from_model: could not build a gesture recognizer from "
                f"{str(path)!r}: {exc}"
            ) from exc
        return cls(
            _MediaPipeImageRecognizer(recognizer, mp),
            gesture_map=gesture_map,
            min_score=min_score,
            min_frames=min_frames,
        )

    def reset(self) -> None:
        """Forget the cue given, the debounce count, the last frame and the counters."""
        self._given = False
        self._last_frame: CameraFrame | None = None
        self._streak_sign: str | None = None
        self._streak = 0
        self.n_frames = 0
        self.n_errors = 0
        self.last_error: Exception | None = None
        self.last_sign: str | None = None

    def close(self) -> None:
        """Release the recogniser's resources if it has a ``close`` method."""
        close: Callable[[], object] | None = getattr(self.recognizer, "close", None)
        if callable(close):
            close()

    def sign_of(self, result: Any) -> str | None:
        """The accepted sign (normalised name) of one recogniser result, ``None`` if none.

        Per hand, the top category counts if its score is at least
        ``min_score`` and it is mapped; the highest-scoring such hand wins.
        """
        best: tuple[str, float] | None = None
        for categories in getattr(result, "gestures", None) or ():
            top = _top_category(categories)
            if top is None or top[1] < self.min_score:
                continue
            if self.gesture_map.kind_of(top[0]) is None:
                continue
            if best is None or top[1] > best[1]:
                best = (normalize_sign(top[0]), top[1])
        return None if best is None else best[0]

    def update(self, obs: Observation) -> Cue | None:
        """Process a new frame; return the cue on the frame that completes the debounce."""
        frame = obs.camera
        if self._given or frame is None or frame is self._last_frame:
            return None
        self._last_frame = frame
        image = frame.rgb
        self.n_frames += 1
        try:
            result = self.recognizer.recognize(image)
        except Exception as exc:  # a failing recogniser means "no sign on this frame"
            self.n_errors += 1
            self.last_error = exc
            result = None
        sign = None if result is None else self.sign_of(result)
        self.last_sign = sign
        if sign is None:
            self._streak_sign, self._streak = None, 0
            return None
        if sign == self._streak_sign:
            self._streak += 1
        else:
            self._streak_sign, self._streak = sign, 1
        if self._streak < self.min_frames:
            return None
        kind = self.gesture_map.kind_of(sign)
        assert kind is not None  # sign_of only accepts mapped signs
        self._given = True
        return Cue(kind, obs.t_s, _partner_hand(obs))
