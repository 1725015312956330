"""Calibration of micro-parameters against laboratory statistics (fit some classes, predict the rest)."""

from .fit import PARAMETERS, Calibration, CalibrationResult
from .targets import Target, load_target

__all__ = ["PARAMETERS", "Calibration", "CalibrationResult", "Target", "load_target"]
