"""The swarm network: relays agents' MAVLink over the links the RF medium delivers.

``relay`` (the sans-I/O hub), ``loop`` (its I/O loop, both modes), ``cli`` (the process).
"""
