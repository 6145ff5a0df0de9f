"""Reliability analysis, independent of structures: the reliability problem, the result records
and the checks every answer gets, series systems, sampling estimators, the back-end base class
and its option validation, the registry of back-ends and the loading of plugins into it, and
:func:`~robustrel.analyze`.

May import :mod:`robustrel.limit_states` (for the limit-state interface), everything below it and
:mod:`robustrel.hookspecs`.  It never imports a plugin, OpenTURNS or chaospy.
"""
