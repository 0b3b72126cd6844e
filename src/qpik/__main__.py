"""``python -m qpik``: the same as the ``qpik`` command."""

import sys

from qpik.cli import main

sys.exit(main())
