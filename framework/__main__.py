"""``python -m robustrel``: the ``robustrel`` command line."""

from ._cli import main

raise SystemExit(main())
