"""``python -m berry_cli``: the ``berry`` command."""

import sys

from berry_cli.cli import main

sys.exit(main())
