"""``python -m swarmlink`` runs ``swarmlink``."""

import sys

from swarmlink.cli import main

if __name__ == "__main__":
    sys.exit(main())
