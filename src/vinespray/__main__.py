"""``python -m vinespray``: the ``vinespray`` command."""

import sys

from vinespray.cli import main

sys.exit(main())
