"""Calibrated frames for robot controllers: ``calib export`` (docs/file-formats.md, "Controller
frames"). The conventions themselves, both ways, are in :mod:`calib.io.controller`."""

from .formats import DEFAULT_PARENTS, FORMATS, ExportFormat, Target, export_text
from .source import FRAME_KINDS, MAX_RESULT_BYTES, Frame, check_rigid, load_frames, result_frames

__all__ = ["FORMATS", "ExportFormat", "Target", "export_text", "DEFAULT_PARENTS",
           "FRAME_KINDS", "MAX_RESULT_BYTES", "Frame", "check_rigid", "load_frames", "result_frames"]
