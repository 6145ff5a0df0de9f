"""The random parameters: named marginal distributions, their physical domains, the Gaussian
copula (Nataf) that correlates them, and the map between physical and standard normal space.

The lowest domain layer: it may import :mod:`robustrel.arrays` and :mod:`robustrel.errors` only.
"""
