"""Benchmarks and studies of calib, run as ``python -m calib_synth.study STUDY [options]``.

Each study is one module of :mod:`calib_synth.studies` (``ellipse-bias`` is
``calib_synth.studies.ellipse_bias``): its docstring is the study's ``--help``, its ``add_parser(sub)``
adds the study's options, its ``run(args)`` runs it and returns the exit code. This module only
dispatches. Every study prints a table and, with ``--json OUT``, writes its numbers as JSON
(with ``--json -`` the JSON goes to stdout and the table to stderr). Nothing here asserts a
speed: the numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import sys

import calib_synth.studies.cartesian
import calib_synth.studies.check_drift
import calib_synth.studies.crlb
import calib_synth.studies.ellipse_bias
import calib_synth.studies.fuzz
import calib_synth.studies.handeye
import calib_synth.studies.handeye_auto
import calib_synth.studies.handeye_kinhec
import calib_synth.studies.handeye_real
import calib_synth.studies.handeye_reml
import calib_synth.studies.handeye_sigma
import calib_synth.studies.handeye_speed
import calib_synth.studies.huge
import calib_synth.studies.intrinsics
import calib_synth.studies.intrinsics_accuracy
import calib_synth.studies.intrinsics_crossval
import calib_synth.studies.intrinsics_sigma
import calib_synth.studies.intrinsics_warp
import calib_synth.studies.markers
import calib_synth.studies.points
import calib_synth.studies.rig
import calib_synth.studies.rig_handeye
import calib_synth.studies.robust
import calib_synth.studies.scale
import calib_synth.studies.slit_motion
import calib_synth.studies.slit_sensors
import calib_synth.studies.speed
import calib_synth.studies.throughput
import calib_synth.studies.work_point

#: The study modules, in the order of ``python -m calib_synth.study --help``.
STUDIES = tuple(getattr(calib_synth.studies, m) for m in (
    "throughput", "points", "ellipse_bias", "crlb", "speed", "robust", "handeye", "cartesian", "handeye_sigma",
    "handeye_real", "handeye_kinhec", "slit_motion", "slit_sensors", "handeye_speed", "intrinsics",
    "intrinsics_accuracy", "intrinsics_crossval", "intrinsics_sigma", "intrinsics_warp", "markers", "huge",
    "scale", "fuzz", "rig", "check_drift", "work_point", "rig_handeye", "handeye_auto",
    "handeye_reml"))
#: Study name (the subcommand) -> its module.
BY_NAME = {study.NAME: study for study in STUDIES}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m calib_synth.study", description="Benchmarks and studies of calib.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for study in STUDIES:
        study.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return BY_NAME[args.command].run(args)


if __name__ == "__main__":
    sys.exit(main())
