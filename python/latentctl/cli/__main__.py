"""``python -m latentctl.cli``: the same as the ``latentctl`` command."""

import sys

from latentctl.cli import main

sys.exit(main())
