"""``python -m vsdrake``: the ``vsdrake`` command (:func:`vsdrake.cli.main`)."""

import sys

from vsdrake.cli import main

sys.exit(main())
