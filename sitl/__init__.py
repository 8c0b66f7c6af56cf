"""JSBSim glider SITL that speaks MAVLink as an autopilot does (see the SITL issue)."""
