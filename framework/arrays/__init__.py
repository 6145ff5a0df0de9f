"""Stacks of samples as arrays: the thread pool of the batched kernels, work on a stack in
blocks, and arguments that must be real numbers.

The foundation under every layer: it imports numpy and :mod:`robustrel.errors` only.
"""
