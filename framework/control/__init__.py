"""Control: controllers, the loop delay and its Pade block, the closed loop assembled for a batch
of parameters, the excitation densities it is driven by, and the design recipes (LQR, the
delay-aware Kalman filter of an LQG compensator, phase correction).

May import :mod:`robustrel.structures` and everything below it.
"""
