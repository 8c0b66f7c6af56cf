"""JSBSim glider SITL that speaks MAVLink 2 as an autopilot does (``swarmlink-sitl``).

Inside out: ``autopilot`` (pure guidance and inner loops), ``airframe`` (release state and the
measured envelope, no JSBSim), ``fdm`` (the JSBSim wrapper that calls the autopilot), ``endpoint``
and ``reports`` (the sans-I/O MAVLink face), ``node`` (glider + face + clock, no socket), ``loop``
(its I/O loop, both modes), ``cli`` (the UDP process).
"""
