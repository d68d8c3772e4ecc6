"""``python -m caldoe``: the ``caldoe`` command line."""

import sys

from caldoe.service.cli import main

sys.exit(main())
