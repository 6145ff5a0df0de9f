"""Limit states: vectorised functions of the physical parameters, each component <= 0 on failure.

The :class:`~robustrel.LimitState` interface and :class:`~robustrel.FunctionLimitState`, the
stability limit state with its mode tracking, the RMS response and RMS control limit states with
their batched Lyapunov solves, and the exact sensitivities of eigenvalues and RMS responses.

May import :mod:`robustrel.control` and everything below it.
"""
