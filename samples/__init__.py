"""Bundled sample data for ``calib demo`` (installed as the package ``calib.samples``).

See SOURCE.txt for where each file comes from.
"""
