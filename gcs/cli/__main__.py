"""``python -m gcs.cli``: the ``fwswarm`` console script."""

import sys

from gcs.cli.main import main

sys.exit(main())
