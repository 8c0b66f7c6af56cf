"""swarmlink as a test harness: real components on 127.0.0.1 for users' own integration tests.

The pytest plugin (:mod:`swarmlink.testing.plugin`, registered as the ``swarmlink`` entry point)
gives the fixtures; the helpers behind them can be used without pytest:

* :mod:`~swarmlink.testing.processes`: child processes up on their ready line, stopped at close;
* :mod:`~swarmlink.testing.bus`: a CAN bus server, emulated CC2420 radios with the RF medium,
  :func:`~swarmlink.testing.bus.assert_frames`;
* :mod:`~swarmlink.testing.mavlink`: glider SITLs, a pymavlink station with ArduPilot-autotest
  style waits, a controller daemon;
* :mod:`~swarmlink.testing.swarm`: a whole scenario run, :func:`~swarmlink.testing.swarm.assert_all_inside`;
* :mod:`~swarmlink.testing.leaks`: what a test left running.

This package imports nothing itself, so the plugin costs a pytest start almost nothing.
"""
