"""Free-surface lattice-Boltzmann simulation of the pours.

Importing this package is cheap; taichi is imported by :mod:`pourgen.sim.solver`.
Main entry points: :class:`pourgen.sim.solver.FreeSurfaceLBM`, :class:`pourgen.units.Units`,
:func:`pourgen.sim.validate.run_case`.
"""
