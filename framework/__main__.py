"""``python -m robustrel``: the ``robustrel`` command line."""

from .cli import main

raise SystemExit(main())
