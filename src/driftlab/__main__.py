"""``python -m driftlab``: the same as the ``driftlab`` command."""

import sys

from driftlab.cli import main

sys.exit(main())
