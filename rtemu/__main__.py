"""``python -m rtemu`` runs the command line."""

import sys

from rtemu.cli import main

sys.exit(main())
