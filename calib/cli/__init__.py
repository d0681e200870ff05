"""The ``calib`` command line: :func:`main` dispatches to one module per command."""

from .main import build_parser, main, sample_path

__all__ = ["build_parser", "main", "sample_path"]
