"""The Jinja2 template of the HTML report (``report.html.j2``), package data read by
:mod:`robustrel.reports.html` through ``jinja2.PackageLoader``; it holds no Python code and
imports nothing.
"""
