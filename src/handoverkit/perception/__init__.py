"""What a robot perceives beyond its own raw sensor streams: partner cues, the object's face.

:mod:`handoverkit.perception.cues` defines the :class:`~handoverkit.perception.cues.CueSource`
interface the handover state machines wait on (seed 004 III: a gesture starts
the H2R or R2H handover) and a scripted source; :mod:`handoverkit.perception.gestures`
implements it from the eye-in-hand camera (a scripted visible sign, a
MediaPipe Gesture Recognizer adapter). :mod:`handoverkit.perception.homography`
tracks the object's planar face and yields the 3-D features that seed 004's
visual servoing (:mod:`handoverkit.control.visual_servo`) runs on (OpenCV,
the ``vision`` extra, imported only when a tracker is built).
"""

from handoverkit.perception.cues import Cue, CueKind, CueSource, ScriptedCueSource
from handoverkit.perception.gestures import (
    EyeInHandCamera,
    GestureMap,
    MediaPipeGestureSource,
    VisibleScriptedGestureSource,
)
from handoverkit.perception.homography import (
    CameraIntrinsics,
    HomographyTracker,
    TrackResult,
    features_3d,
    features_from_homography,
)

__all__ = [
    "CameraIntrinsics",
    "Cue",
    "CueKind",
    "CueSource",
    "EyeInHandCamera",
    "GestureMap",
    "HomographyTracker",
    "MediaPipeGestureSource",
    "ScriptedCueSource",
    "TrackResult",
    "VisibleScriptedGestureSource",
    "features_3d",
    "features_from_homography",
]
