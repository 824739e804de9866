"""smartbrake: FMU-based toolchain for the controlled hydraulic brake of a wind turbine."""

__version__ = "0.1.0"
