"""JSBSim glider SITL that speaks MAVLink 2 as an autopilot does (``swarmlink-sitl``).

Layers, inside out: ``autopilot`` (pure guidance and inner loops), ``vehicle`` (sans-I/O MAVLink
face), ``fdm`` (JSBSim wrapper that calls the autopilot), ``node`` (glider + face + clock, no
sockets), ``cli`` (the UDP process), ``launch`` (start one as a child process).
"""
