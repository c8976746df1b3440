"""`python -m cosam_cli ARGS`: what `scripts/cosam ARGS` runs."""

import sys

from .main import main

sys.exit(main())
