"""Emulated MicaZ (CC2420) radio firmware and RF medium on a CAN bus (see the radio issue)."""
