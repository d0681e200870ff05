"""The ``calib`` command line: :func:`main` dispatches to one module per command."""

from .demo import sample_path
from .main import build_parser, main

__all__ = ["build_parser", "main", "sample_path"]
