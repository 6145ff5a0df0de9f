"""Illustrative problems that are not from the paper: a ten-story building with an active mass
driver on its roof.

May import everything below :mod:`robustrel.reports`, like :mod:`robustrel.paper`.
"""
