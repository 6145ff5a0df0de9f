"""Built-in back-ends of robustrel, registered through the ``robustrel`` entry-point group
exactly as a third party's are: ``form_sorm`` (the in-house FORM and SORM with their design-point
searches), ``sampling`` (crude Monte Carlo and importance sampling), ``openturns`` (OpenTURNS'
FORM, SORM and samplers) and ``chaospy_pce`` (polynomial chaos on chaospy).

A plugin imports only :mod:`robustrel` and :mod:`robustrel.plugin` from the core (and other
modules of :mod:`robustrel.plugins`); the core never imports a plugin.
"""
