"""``python -m a3d.cli``: how the HIL runner starts each part of a flight as a process."""

import sys

from a3d.cli import main

sys.exit(main())
