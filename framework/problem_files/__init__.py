"""Problem files: a controlled structure with random parameters, its controllers, limit states and
back-ends, written in TOML.

Reading the text (with the line of every key), the typed checks that collect every error, the
schema of each table, the expressions of parameter names in matrix entries, building the robustrel
objects, and running every (controller, limit state) with every back-end.

May import :mod:`robustrel.reliability` and everything below it.
"""
