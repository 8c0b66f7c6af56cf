"""The per-vehicle controller daemon (``swarmlink-agent``), built as the SITL is: ``endpoint``
(its MAVLink face), ``controller`` (the formation law at the reference point), ``node`` (the two
wired, sans-I/O), ``loop`` (its I/O loop, both modes), ``config`` and ``cli``.
"""
