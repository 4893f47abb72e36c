"""``python -m sitl.jobs.report RUN_DIR``: rebuild the report of a run folder."""

import sys

from sitl.jobs.report.page import main

sys.exit(main())
