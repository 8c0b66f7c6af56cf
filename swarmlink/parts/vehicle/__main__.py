"""``python -m sitl`` runs ``swarmlink-sitl``."""

import sys

from swarmlink.parts.vehicle.cli import main

if __name__ == "__main__":
    sys.exit(main())
