"""``python -m gcs`` is ``mars-gcs``."""

import sys

from gcs.cli import main

sys.exit(main())
