"""`python -m firmware_sim` is `swarmlink-radio`."""

from firmware_sim.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
