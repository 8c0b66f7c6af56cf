"""``python -m sitl`` runs ``swarmlink-sitl``."""

import sys

from sitl.cli import main

if __name__ == "__main__":
    sys.exit(main())
