"""``python -m swarmlink.parts.agent`` runs ``swarmlink-agent``."""

import sys

from swarmlink.parts.agent.cli import main

if __name__ == "__main__":
    sys.exit(main())
