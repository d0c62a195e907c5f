"""Delay calibration (paper, section 3.2): estimators, readers of real recordings, rigs in simulation.

Estimators (each returns ``Estimate``s: value, standard error, n, residual;
each raises ``ValueError`` naming what is wrong with its input):

- ``estimate_t_readout`` (``readout``): camera stamps vs arrival times;
- ``estimate_t_camera`` (``led``): frames of the LED strip vs their stamps;
- ``estimate_sway`` (``sway``): screen latency, t_proprio, t_motion and tau
  from a film of the sinusoidal sway (``extract_tracks`` reads the pixels);
- ``estimate_lag_from_log`` (``lag_log``): the same sway from a joint log.

Recordings (``readers``): ``read_joint_log`` (CSV / parquet, column map and
units), ``read_frames`` / ``write_frames`` (a folder of images +
``frames.csv``), ``load_layout``. Simulation (``harness``): ``simulate_led``,
``simulate_sway``. Output (``delays_yaml``): the YAML a scenario accepts.
The history-buffer lookup for compensation is ``rtvla.models.joint_history``.
"""

from rtvla.analysis.calibration.estimate import Estimate, SineFit, fit_sine
from rtvla.analysis.calibration.lag_log import LogLagEstimate, estimate_lag_from_log
from rtvla.analysis.calibration.led import estimate_t_camera
from rtvla.analysis.calibration.readers import FrameSet, JointLog, load_layout, read_frames, read_joint_log, write_frames
from rtvla.analysis.calibration.readout import estimate_t_readout
from rtvla.analysis.calibration.sway import SwayEstimate, TrackLine, estimate_sway, extract_tracks

__all__ = [
    "Estimate", "SineFit", "fit_sine", "estimate_t_readout", "estimate_t_camera", "estimate_sway",
    "extract_tracks", "TrackLine", "SwayEstimate", "estimate_lag_from_log", "LogLagEstimate", "FrameSet",
    "JointLog", "read_joint_log", "read_frames", "write_frames", "load_layout",
]
