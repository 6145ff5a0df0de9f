"""The public modules of robustrel: the names users and plugin writers import.

``robustrel`` holds what a user poses a problem with and reads the answer from; the others are
the faces for back-end writers, controller design, comparisons, reports, the paper and the
command line, and the built-in plugins' modules (for their back-end classes' options).  Every
other module is the implementation (documented in docs/architecture.md) and may change.
"""

PUBLIC_MODULES = (
    "robustrel", "robustrel.plugin", "robustrel.testing", "robustrel.control.design",
    "robustrel.compare", "robustrel.reports.comparison", "robustrel.reports.html",
    "robustrel.paper.reproduction", "robustrel.paper.spencer1994", "robustrel.hookspecs",
    "robustrel.errors", "robustrel.cli",
)

PLUGIN_MODULES = (
    "robustrel.plugins.form_sorm", "robustrel.plugins.sampling", "robustrel.plugins.openturns",
    "robustrel.plugins.chaospy_pce",
)
