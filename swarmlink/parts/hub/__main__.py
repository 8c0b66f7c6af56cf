"""``python -m swarmlink.parts.hub`` runs the swarm hub of a sitl-mode run."""

import sys

from swarmlink.parts.hub.cli import main

if __name__ == "__main__":
    sys.exit(main())
