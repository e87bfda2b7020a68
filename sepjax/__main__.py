"""``python -m sepjax``: the same as the ``sepjax`` command."""

import sys

from sepjax.commands.cli import main

sys.exit(main())
