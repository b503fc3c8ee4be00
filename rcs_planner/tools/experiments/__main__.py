"""``python -m rcs_planner.tools.experiments``: the same as ``rcs-experiments``."""

import sys

from rcs_planner.tools.experiments import main

sys.exit(main())
