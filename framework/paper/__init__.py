"""Spencer et al. (1994): the paper's two examples ready-made (the SDOF tendon structure and the
three-story building, with their published numbers), their side-by-side reproduction, and the
stated tolerances with the recorded reason for every gap beyond them.

May import :mod:`robustrel.reports` and everything below it.
"""
