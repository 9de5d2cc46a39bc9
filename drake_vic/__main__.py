"""``python -m drake_vic`` is the ``drake-vic`` command."""

import sys

from drake_vic.cli import main

sys.exit(main())
