"""pourgen: labelled datasets of liquid pours, simulated, rendered and learned from.

Importing the package is cheap: taichi, GL, torch and ray are imported only by the
modules that need them (``pourgen.sim``, ``pourgen.render``, ``train``, the Ray executor).
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
