"""The studies of ``python -m calib_synth.study``, one module per study.

Each module (``ellipse-bias`` is :mod:`calib_synth.studies.ellipse_bias`) has ``NAME`` (the study's
subcommand), a docstring that is its ``--help`` (the first line is the one-line summary),
``add_parser(sub)`` and ``run(args) -> int`` (the exit code), and the study's functions, which
return the numbers as a dict (the JSON) and format them as a table. ``_common`` holds what
they share. ``calib_synth.study`` is the dispatcher.
"""
