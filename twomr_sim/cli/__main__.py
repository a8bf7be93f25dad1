"""``python -m twomr_sim.cli``: the ``twomr`` command."""

import sys

from . import main

sys.exit(main())
