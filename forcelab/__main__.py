"""``python -m forcelab`` is the ``forcelab`` command."""

import sys

from .cli import main

sys.exit(main())
