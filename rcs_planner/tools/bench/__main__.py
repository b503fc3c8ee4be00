"""``python -m rcs_planner.tools.bench``: the same as ``rcs-bench``."""

import sys

from rcs_planner.tools.bench import main

sys.exit(main())
