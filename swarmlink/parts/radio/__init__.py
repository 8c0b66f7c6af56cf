"""Emulated MicaZ (CC2420) radio firmware and RF medium on a CAN bus (docs/theory.md §18–23).

* ``cc2420``  — the radio at register level: PA_LEVEL table, RSSI/LQI registers, energy in mJ;
* ``medium``  — the RF channel, pure numpy: positions and powers in, RSS/CIR/delivery out;
* ``node``    — the firmware, sans-I/O: ``on_frame(msg, now_s)`` / ``tick(now_s)`` -> frames;
* ``air``     — the medium as a bus participant (node 127): packets in, RSSI reports out;
* ``loop``    — the same endpoints in memory (lock-stepped) or on a python-can bus (clocked);
* ``table53`` — the thesis' Table 5.3 five-client experiment;
* ``cli``     — ``swarmlink-radio`` (``python -m firmware_sim``).
"""
