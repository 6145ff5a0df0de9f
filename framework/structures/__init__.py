"""Structures: the uncontrolled plant ``z' = A z + B u + E w`` as a function of its parameters.

The :class:`~robustrel.Structure` interface, any linear second-order structure
(:class:`~robustrel.LinearStructure` with its damping models), first-order models
(:class:`~robustrel.StateSpaceStructure`), the paper's :class:`~robustrel.ShearBuilding`, and the
control devices that load a structure (tendons, braces, active mass drivers).

May import :mod:`robustrel.uncertainty`, :mod:`robustrel.arrays` and :mod:`robustrel.errors`.
"""
