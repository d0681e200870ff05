"""The studies of ``python -m synth.study``, one module per study.

Each module (``ellipse-bias`` is :mod:`synth.studies.ellipse_bias`) has ``NAME`` (the study's
subcommand), a docstring that is its ``--help`` (the first line is the one-line summary),
``add_parser(sub)`` and ``run(args) -> int`` (the exit code), and the study's functions, which
return the numbers as a dict (the JSON) and format them as a table. ``_common`` holds what
they share. ``synth.study`` is the dispatcher.
"""
