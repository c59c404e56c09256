"""``python -m visloc.cli``: the command line."""

import sys

from visloc.cli.main import main

sys.exit(main())
