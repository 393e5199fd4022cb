"""Time-parameterization with TOPPRA: joint path -> trajectory sampled at the controller rate.

>>> res = TimeParameterizer(model, TimingConfig(rate_hz=100.0)).parameterize(path)
>>> res.status, res.duration, res.max_acc_ratio
>>> timed = res.timed  # raises ResultUnavailable unless res.status is OK
"""

from rotri_exec.timing.config import TimingConfig
from rotri_exec.timing.parameterizer import TimeParameterizer
from rotri_exec.timing.result import SegmentInfo, TimingResult, TimingStatus
from rotri_exec.timing.segments import StopReason

__all__ = ["SegmentInfo", "StopReason", "TimeParameterizer", "TimingConfig", "TimingResult", "TimingStatus"]
