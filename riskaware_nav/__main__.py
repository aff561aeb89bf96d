"""``python -m riskaware_nav`` (and ``torchrun -m riskaware_nav``): the ``riskaware-nav`` tool."""

from __future__ import annotations

import sys

from riskaware_nav.cli import main

if __name__ == '__main__':
    sys.exit(main())
