"""Stateful estimators fed by sensors, one module per concept.

- :mod:`~handoverkit.estimation.load_share`: load share ``alpha`` and the
  internal wrench from a raw wrist F/T stream, with calibration (seed 000
  IV-A, VI-2).
- :mod:`~handoverkit.estimation.handover_pose`: where the handover will happen,
  from the partner's tracked hand (seed 000 V-C).
- :mod:`~handoverkit.estimation.lugre`: the LuGre slip observer on the
  rotation about the centre of rotation (seed 004 II-A, eq. 1-2).
- :mod:`~handoverkit.estimation.smoothing`: Savitzky-Golay smoothing and
  differentiation, offline and causal (seed 000 IV-A).

Each estimator is a small class with frozen, validated parameters; the
numerics under it are module-level functions. Estimators run inside the
1 kHz control loop, so a bad sample never raises there: it is rejected,
flagged and counted, and the last good estimate is held.
"""

from handoverkit.estimation.handover_pose import (
    HandoverPoseParams,
    HandoverPosePredictor,
    HandoverPrediction,
)
from handoverkit.estimation.load_share import (
    LoadShareEstimate,
    LoadShareEstimator,
    LoadShareParams,
)
from handoverkit.estimation.lugre import LuGreObserver, LuGreParams
from handoverkit.estimation.smoothing import SavitzkyGolayDifferentiator, savgol

__all__ = [
    "HandoverPoseParams",
    "HandoverPosePredictor",
    "HandoverPrediction",
    "LoadShareEstimate",
    "LoadShareEstimator",
    "LoadShareParams",
    "LuGreObserver",
    "LuGreParams",
    "SavitzkyGolayDifferentiator",
    "savgol",
]
