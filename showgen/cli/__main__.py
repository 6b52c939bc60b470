"""``python -m showgen.cli``: the ``showgen`` command."""

import sys

from . import main

sys.exit(main())
