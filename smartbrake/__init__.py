"""smartbrake: FMU-based toolchain for the controlled hydraulic brake of a wind turbine."""

import pkgutil

__version__ = "0.1.0"

# Run from the repository root, ./smartbrake/ (the top-level modules only) comes first on
# sys.path, ahead of the installed package; its subpackages (smartbrake.scenarios from
# scenarios/, ...) are then found in the installed package's folder, which this adds.
__path__ = pkgutil.extend_path(__path__, __name__)
