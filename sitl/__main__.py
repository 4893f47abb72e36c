import sys

from sitl.jobs.cli import main

sys.exit(main())
