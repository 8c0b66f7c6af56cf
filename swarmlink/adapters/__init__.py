"""Bytes <-> typed values at the edges: MAVLink, CAN, and the contracts between processes."""
