"""``python -m calib.cli``: the same as the ``calib`` command."""

import sys

from .main import main

sys.exit(main())
