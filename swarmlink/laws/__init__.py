"""The laws: pure numpy, no I/O, no clock (docs/theory.md). Nothing here imports another layer."""
