"""Time-parameterised joint trajectories resampled at the controller period for servoJ streaming."""

from __future__ import annotations

import numpy as np

from grasp.robot.errors import EnvelopeViolation


def resample(times_s, q_samples, period_s: float) -> np.ndarray:
    """Joint samples (N x 6, rad) every `period_s` from t = 0 to the last time, by linear interpolation.

    Times must start at 0 and increase strictly; raises EnvelopeViolation otherwise (nothing is sent).
    """
    times = np.asarray(times_s, dtype=float)
    q = np.asarray(q_samples, dtype=float)
    if times.ndim != 1 or q.shape != (len(times), 6) or len(times) < 2:
        raise EnvelopeViolation(f"trajectory: need matching times (N) and joints (N x 6), N >= 2; got "
                                f"{times.shape} and {q.shape}")
    if times[0] != 0 or np.any(np.diff(times) <= 0) or not np.all(np.isfinite(q)):
        raise EnvelopeViolation("trajectory: times must start at 0 and increase; joints must be finite")
    grid = np.arange(0.0, times[-1] + 0.5 * period_s, period_s)
    return np.column_stack([np.interp(grid, times, q[:, j]) for j in range(6)])
