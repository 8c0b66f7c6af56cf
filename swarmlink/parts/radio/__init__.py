"""Emulated MicaZ (CC2420) radio firmware and the RF medium on a CAN bus (docs/theory.md §18–23).

The chip and the channel models are laws (:mod:`swarmlink.laws.cc2420`,
:mod:`swarmlink.laws.channel`); here:

* ``node``    — the firmware, sans-I/O: ``on_frame(msg, now_s)`` / ``tick(now_s)`` -> frames;
* ``air``     — the medium as a bus participant (node 127): packets in, RSSI reports out;
* ``loop``    — the ``Router`` of one process's endpoints, and ``RadioLoop`` on a bus and a clock;
* ``table53`` — the thesis' Table 5.3 five-client experiment;
* ``host``    — a scenario's radios and medium (fast mode, and the radio host of sitl mode);
* ``cli``     — ``swarmlink-radio`` (``python -m swarmlink.parts.radio``).
"""
