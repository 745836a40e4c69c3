"""ipan-hil: teach a pneumatic gantry robot by demonstration with paraconsistent learning cells."""

__version__ = "0.1.0"
