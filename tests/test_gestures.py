"""Gesture cues (seed 004 III): sign map, eye-in-hand visibility, scripted and MediaPipe sources."""

from __future__ import annotations

import math
import sys
from types import ModuleType, SimpleNamespace

import numpy as np
import pytest

from handoverkit.errors import ConfigError, MissingFileError, NotAvailableError
from handoverkit.party import CameraFrame, Observation, TrackedPose
from handoverkit.perception.cues import CueKind, CueSource
from handoverkit.perception.gestures import (
    DEFAULT_SIGNS,
    EyeInHandCamera,
    GestureMap,
    MediaPipeGestureSource,
    VisibleScriptedGestureSource,
    normalize_sign,
)
from handoverkit.perception.homography import CameraIntrinsics
from handoverkit.spatial import quat_from_axis_angle

Q_ID = np.array([1.0, 0.0, 0.0, 0.0])
# TCP rotated so its +z (the camera's optical axis by default) points along world +x.
Q_TCP_FORWARD_X = quat_from_axis_angle(np.array([0.0, math.pi / 2, 0.0]))
P_TCP = np.array([0.4, 0.0, 1.0])


def _obs(t_s, hand=None, image=None, p_ee=P_TCP, q_ee=Q_TCP_FORWARD_X):
    partner = None if hand is None else TrackedPose(t_s, np.asarray(hand, dtype=float), Q_ID)
    return Observation(
        t_s=t_s,
        p_world_ee=np.asarray(p_ee, dtype=float),
        q_world_ee=np.asarray(q_ee, dtype=float),
        twist_world_ee=np.zeros(6),
        partner=partner,
        camera=None if image is None else _frame(t_s, image),
    )


_FRAMES: dict[int, CameraFrame] = {}


def _frame(t_s, image):
    """One frame per image object: the same image at 1 kHz ticks is the same frame."""
    if id(image) not in _FRAMES:  # the dict keeps the image alive, so its id stays unique
        h, w = image.shape[:2]
        _FRAMES[id(image)] = CameraFrame(
            t_s, image, np.zeros((h, w), np.float32), np.zeros(3), Q_ID
        )
    return _FRAMES[id(image)]


# --------------------------------------------------------------------------- GestureMap


def test_default_map_is_the_seeds_turn_left_h2r_turn_right_r2h():
    gm = GestureMap()
    assert dict(gm.signs) == {"turn left": CueKind.H2R, "turn right": CueKind.R2H}
    assert dict(DEFAULT_SIGNS) == dict(gm.signs)
    assert gm.kind_of("turn left") is CueKind.H2R
    assert gm.kind_of("Turn_Right") is CueKind.R2H
    assert gm.kind_of("Thumb_Up") is None
    assert GestureMap({"Turn_Left": "h2r", "turn right": "r2h"}) == gm
    assert hash(GestureMap()) == hash(gm)


def test_custom_map_accepts_mediapipe_canned_names_and_kind_values():
    gm = GestureMap({"Thumb_Up": "h2r", "Thumb_Down": CueKind.R2H})
    assert gm.kind_of("Thumb_Up") is CueKind.H2R
    assert gm.kind_of("thumb up") is CueKind.H2R
    assert gm.kind_of("Thumb_Down") is CueKind.R2H
    assert gm.kind_of("turn left") is None
    assert normalize_sign(" Thumb__Up ") == "thumb up"


@pytest.mark.parametrize(
    "signs",
    [{}, {"": CueKind.H2R}, {"   ": "h2r"}, {"wave": "hand me"}, {"Wave": "h2r", "wave": "r2h"}],
)
def test_bad_maps_raise_config_error(signs):
    with pytest.raises(ConfigError):
        GestureMap(signs)


# --------------------------------------------------------------------------- camera geometry


def test_camera_sees_a_point_straight_ahead_not_behind_outside_or_beyond_range():
    cam = EyeInHandCamera(max_range_m=1.5)
    # TCP at P_TCP looking along world +x.
    assert cam.sees(P_TCP + np.array([0.5, 0.0, 0.0]), P_TCP, Q_TCP_FORWARD_X)
    assert not cam.sees(P_TCP + np.array([-0.5, 0.0, 0.0]), P_TCP, Q_TCP_FORWARD_X)  # behind
    assert not cam.sees(P_TCP + np.array([2.0, 0.0, 0.0]), P_TCP, Q_TCP_FORWARD_X)  # beyond range
    # Half field of view along u: atan(160 / 307.5) ~ 27.5 deg; 45 deg off axis is outside.
    assert not cam.sees(P_TCP + np.array([0.5, 0.5, 0.0]), P_TCP, Q_TCP_FORWARD_X)
    assert cam.sees(P_TCP + np.array([0.5, 0.1, 0.0]), P_TCP, Q_TCP_FORWARD_X)
    assert not cam.sees(P_TCP + np.array([np.nan, 0.0, 0.0]), P_TCP, Q_TCP_FORWARD_X)


def test_camera_frame_is_opencv_and_the_mounting_is_applied():
    cam = EyeInHandCamera()
    # Identity TCP: camera x right = world x, y down = world y, z forward = world z.
    p_cam = cam.to_camera(np.array([0.1, 0.2, 0.5]), np.zeros(3), Q_ID)
    np.testing.assert_allclose(p_cam, [0.1, 0.2, 0.5], atol=1e-12)
    # A camera turned to look along the TCP's -z sees what is behind the hand.
    q_flip = quat_from_axis_angle(np.array([math.pi, 0.0, 0.0]))
    back = EyeInHandCamera(p_tcp_cam=np.array([0.0, 0.0, 0.05]), q_tcp_cam=q_flip)
    assert back.sees(np.array([0.0, 0.0, -0.5]), np.zeros(3), Q_ID)
    assert not back.sees(np.array([0.0, 0.0, 0.5]), np.zeros(3), Q_ID)
    np.testing.assert_allclose(
        back.to_camera(np.array([0.0, 0.0, -0.5]), np.zeros(3), Q_ID), [0.0, 0.0, 0.55], atol=1e-12
    )
    # A pixel in the image corner is just inside; one past it is not.
    k = CameraIntrinsics.d435i_320x240()
    z = 0.5
    corner = np.array([(-0.5 - k.cx) / k.fx * z, (-0.5 - k.cy) / k.fy * z, z])
    assert cam.sees(corner * [0.999, 0.999, 1.0], np.zeros(3), Q_ID)
    assert not cam.sees(corner * [1.01, 1.01, 1.0], np.zeros(3), Q_ID)


def test_camera_config_errors():
    with pytest.raises(ConfigError):
        EyeInHandCamera(max_range_m=0.0)
    with pytest.raises(ConfigError):
        EyeInHandCamera(q_tcp_cam=np.array([2.0, 0.0, 0.0, 0.0]))
    with pytest.raises(ConfigError):
        EyeInHandCamera(p_tcp_cam=np.array([0.0, np.inf, 0.0]))


# --------------------------------------------------------------------------- scripted source


HAND_IN_VIEW = P_TCP + np.array([0.6, 0.05, 0.0])
HAND_OUT_OF_VIEW = P_TCP + np.array([0.0, 0.6, 0.0])


def _run(source, hand_of_t, t_end=2.0, dt=0.001):
    cues = []
    for i in range(round(t_end / dt) + 1):
        t = i * dt
        cue = source.update(_obs(t, hand_of_t(t)))
        if cue is not None:
            cues.append(cue)
    return cues


def test_scripted_gesture_is_recognised_after_recognition_s_in_view():
    src = VisibleScriptedGestureSource(
        "turn right", EyeInHandCamera(), show_at_s=0.5, show_for_s=1.0, recognition_s=0.1
    )
    assert isinstance(src, CueSource)

    # The hand comes into view at 0.8 s, after the sign is shown at 0.5 s.
    def hand(t):
        return HAND_IN_VIEW + np.array([0.0, 0.0, 0.01 * t]) if t >= 0.8 else HAND_OUT_OF_VIEW

    cues = _run(src, hand)
    assert len(cues) == 1
    cue = cues[0]
    assert cue.kind is CueKind.R2H
    assert cue.t_s == pytest.approx(0.9, abs=1e-9)
    np.testing.assert_allclose(cue.p_world, hand(0.9))


def test_scripted_gesture_needs_continuous_view():
    src = VisibleScriptedGestureSource("turn left", EyeInHandCamera(), recognition_s=0.1)

    # In view 0.0-0.08 s (too short), out at 0.08-0.2 s, back in from 0.2 s.
    def hand(t):
        return HAND_OUT_OF_VIEW if 0.08 <= t < 0.2 else HAND_IN_VIEW

    cues = _run(src, hand, t_end=1.0)
    assert [c.kind for c in cues] == [CueKind.H2R]
    assert cues[0].t_s == pytest.approx(0.3, abs=1e-9)
    # reset() starts a new trial: the cue comes again.
    src.reset()
    assert len(_run(src, hand, t_end=1.0)) == 1


def test_scripted_gesture_never_in_view_gives_no_cue():
    src = VisibleScriptedGestureSource("turn left", EyeInHandCamera(), show_at_s=0.2)
    assert _run(src, lambda t: HAND_OUT_OF_VIEW) == []
    # In view only after the sign is no longer shown: no cue either.
    src = VisibleScriptedGestureSource("turn left", EyeInHandCamera(), show_for_s=0.5)
    assert _run(src, lambda t: HAND_IN_VIEW if t > 0.6 else HAND_OUT_OF_VIEW) == []
    # Without a tracked hand: no cue.
    assert _run(src, lambda t: None) == []


def test_scripted_gesture_rejects_unmapped_sign_and_bad_times():
    with pytest.raises(ConfigError):
        VisibleScriptedGestureSource("Thumb_Up", EyeInHandCamera())
    with pytest.raises(ConfigError):
        VisibleScriptedGestureSource("turn left", EyeInHandCamera(), recognition_s=-0.1)
    src = VisibleScriptedGestureSource(
        "Thumb_Up", EyeInHandCamera(), gesture_map=GestureMap({"Thumb_Up": "r2h"})
    )
    assert src.kind is CueKind.R2H


# --------------------------------------------------------------------------- MediaPipe adapter


def _result(*hands):
    """A MediaPipe-shaped result: one list of (name, score) categories per hand."""
    return SimpleNamespace(
        gestures=[[SimpleNamespace(category_name=n, score=s) for n, s in hand] for hand in hands],
        hand_landmarks=[[] for _ in hands],
    )


class FakeRecognizer:
    """Returns scripted results (or raises scripted exceptions) one per call."""

    def __init__(self, results):
        self.results = list(results)
        self.calls = 0

    def recognize(self, image):
        assert image.shape == (4, 4, 3)
        out = self.results[min(self.calls, len(self.results) - 1)]
        self.calls += 1
        if isinstance(out, Exception):
            raise out
        return out


def _frames(n):
    return [np.zeros((4, 4, 3), dtype=np.uint8) for _ in range(n)]


def _feed(src, results, hand=HAND_IN_VIEW):
    """One new frame per result; returns the cues (None where none) per frame."""
    return [src.update(_obs(0.1 * i, hand, img)) for i, img in enumerate(_frames(len(results)))]


LEFT = [("turn left", 0.9), ("None", 0.05)]


def test_mediapipe_debounce_over_min_frames():
    results = [_result(LEFT), _result(LEFT), _result([("None", 0.9)]), *[_result(LEFT)] * 3]
    src = MediaPipeGestureSource(FakeRecognizer(results), min_frames=3)
    assert isinstance(src, CueSource)
    cues = _feed(src, results)
    # Two frames, a break, then three in a row: the cue is on the sixth frame.
    assert [c is not None for c in cues] == [False] * 5 + [True]
    cue = cues[5]
    assert cue.kind is CueKind.H2R
    assert cue.t_s == pytest.approx(0.5)
    np.testing.assert_allclose(cue.p_world, HAND_IN_VIEW)


def test_mediapipe_score_threshold_and_unmapped_sign():
    low = _result([("turn left", 0.4), ("None", 0.3)])
    thumb = _result([("Thumb_Up", 0.95)])
    src = MediaPipeGestureSource(FakeRecognizer([low] * 5), min_frames=1)
    assert all(c is None for c in _feed(src, [low] * 5))
    src = MediaPipeGestureSource(FakeRecognizer([thumb] * 5), min_frames=1)
    assert all(c is None for c in _feed(src, [thumb] * 5))
    # The same frames count once the threshold is lowered / the name is mapped.
    src = MediaPipeGestureSource(FakeRecognizer([low]), min_frames=1, min_score=0.35)
    assert _feed(src, [low])[0].kind is CueKind.H2R
    gm = GestureMap({"Thumb_Up": "r2h"})
    src = MediaPipeGestureSource(FakeRecognizer([thumb]), min_frames=1, gesture_map=gm)
    assert _feed(src, [thumb])[0].kind is CueKind.R2H


def test_mediapipe_top_category_per_hand_and_best_hand():
    # Hand 1's top category is unmapped; hand 2 shows "turn right": hand 2's sign counts.
    two = _result([("Open_Palm", 0.8), ("turn left", 0.7)], [("turn right", 0.6)])
    src = MediaPipeGestureSource(FakeRecognizer([two]), min_frames=1)
    cue = _feed(src, [two])[0]
    assert cue.kind is CueKind.R2H


def test_mediapipe_repeated_frame_is_processed_once():
    rec = FakeRecognizer([_result(LEFT)])
    src = MediaPipeGestureSource(rec, min_frames=3)
    img = np.zeros((4, 4, 3), dtype=np.uint8)
    for i in range(10):  # the same frame at 1 kHz ticks
        assert src.update(_obs(0.001 * i, HAND_IN_VIEW, img)) is None
    assert rec.calls == 1 and src.n_frames == 1
    assert src.update(_obs(0.02, HAND_IN_VIEW, None)) is None
    assert rec.calls == 1


def test_mediapipe_exception_is_counted_and_breaks_the_streak():
    boom = RuntimeError("recognizer crashed")
    results = [_result(LEFT), _result(LEFT), boom, _result(LEFT), _result(LEFT), _result(LEFT)]
    src = MediaPipeGestureSource(FakeRecognizer(results), min_frames=3)
    cues = _feed(src, results)
    assert [c is not None for c in cues] == [False] * 5 + [True]
    assert src.n_errors == 1 and src.last_error is boom


def test_mediapipe_one_cue_per_trial_and_reset_clears():
    results = [_result(LEFT)] * 6
    src = MediaPipeGestureSource(FakeRecognizer(results), min_frames=2)
    cues = _feed(src, results, hand=None)
    assert sum(c is not None for c in cues) == 1
    assert cues[1] is not None and cues[1].p_world is None  # no tracked hand: no location
    src.reset()
    assert src.n_frames == 0 and src.n_errors == 0 and src.last_sign is None
    cues = _feed(src, results[:2])
    assert cues[0] is None and cues[1] is not None


def test_mediapipe_config_errors():
    with pytest.raises(ConfigError):
        MediaPipeGestureSource(object())
    with pytest.raises(ConfigError):
        MediaPipeGestureSource(FakeRecognizer([]), min_score=1.5)
    with pytest.raises(ConfigError):
        MediaPipeGestureSource(FakeRecognizer([]), min_frames=0)


def test_from_model_missing_file_names_it(tmp_path):
    missing = tmp_path / "gesture_recognizer.task"
    with pytest.raises(MissingFileError, match=r"gesture_recognizer\.task"):
        MediaPipeGestureSource.from_model(missing)


def test_from_model_without_mediapipe_says_how_to_install(tmp_path, monkeypatch):
    model = tmp_path / "gestures.task"
    model.write_bytes(b"not a real model")
    for name in ("mediapipe", "mediapipe.tasks", "mediapipe.tasks.python"):
        monkeypatch.setitem(sys.modules, name, None)  # import of a None entry fails
    monkeypatch.setitem(sys.modules, "mediapipe.tasks.python.vision", None)
    with pytest.raises(NotAvailableError, match="pip install mediapipe"):
        MediaPipeGestureSource.from_model(model)


def test_from_model_builds_an_image_mode_recognizer(tmp_path, monkeypatch):
    """The MediaPipe wiring, against stand-in modules shaped like mediapipe's API."""
    model = tmp_path / "gestures.task"
    model.write_bytes(b"model")
    built = {}

    class Recognizer:
        closed = False

        @classmethod
        def create_from_options(cls, options):
            built["options"] = options
            return cls()

        def recognize(self, mp_image):
            built["image"] = mp_image
            return _result(LEFT)

        def close(self):
            Recognizer.closed = True

    mp = ModuleType("mediapipe")
    mp.Image = lambda image_format, data: SimpleNamespace(format=image_format, data=data)
    mp.ImageFormat = SimpleNamespace(SRGB="srgb")
    tasks = ModuleType("mediapipe.tasks.python")
    tasks.BaseOptions = lambda model_asset_path: SimpleNamespace(path=model_asset_path)
    vision = ModuleType("mediapipe.tasks.python.vision")
    vision.GestureRecognizerOptions = lambda **kw: SimpleNamespace(**kw)
    vision.RunningMode = SimpleNamespace(IMAGE="image")
    vision.GestureRecognizer = Recognizer
    monkeypatch.setitem(sys.modules, "mediapipe", mp)
    monkeypatch.setitem(sys.modules, "mediapipe.tasks", ModuleType("mediapipe.tasks"))
    monkeypatch.setitem(sys.modules, "mediapipe.tasks.python", tasks)
    monkeypatch.setitem(sys.modules, "mediapipe.tasks.python.vision", vision)

    src = MediaPipeGestureSource.from_model(model, min_frames=1, num_hands=1)
    opts = built["options"]
    assert opts.base_options.path == str(model)
    assert opts.running_mode == "image" and opts.num_hands == 1
    frame = np.zeros((4, 4, 3), dtype=np.uint8)
    cue = src.update(_obs(0.0, HAND_IN_VIEW, frame))
    assert cue is not None and cue.kind is CueKind.H2R
    assert built["image"].format == "srgb" and built["image"].data.shape == (4, 4, 3)
    src.close()
    assert Recognizer.closed
