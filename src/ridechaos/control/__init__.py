"""Chaos control on the active suspension: the controllers (one module each), the closed loop as a delay
equation, its Floquet multipliers, robustness studies and the full-car loop."""
