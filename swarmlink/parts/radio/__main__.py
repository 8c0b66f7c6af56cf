"""`python -m firmware_sim` is `swarmlink-radio`."""

from swarmlink.parts.radio.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
