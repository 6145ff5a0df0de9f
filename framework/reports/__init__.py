"""Reports of results: the terminal table and the Markdown report of a comparison, the
self-contained HTML page (Jinja2 template, figures as inline SVG), the Monte Carlo distribution
functions of the figures, how a number is shown, and atomic file output.

May import :mod:`robustrel.compare`, :mod:`robustrel.reliability` and everything below them.
"""
