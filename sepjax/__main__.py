"""``python -m sepjax``: the same as the ``sepjax`` command."""

import sys

from sepjax.cli import main

sys.exit(main())
