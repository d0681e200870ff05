"""The ``calib`` command line: :func:`main` dispatches to one module per command."""

from .main import build_parser, main

__all__ = ["build_parser", "main", "sample_path"]


def __getattr__(name: str):
    """``sample_path``, imported from :mod:`.demo` on first use: ``calib --help`` imports no command."""
    if name == "sample_path":
        from .demo import sample_path

        return sample_path
    raise AttributeError(f"module 'calib.cli' has no attribute {name!r}")
