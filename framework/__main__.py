"""``python -m robustrel``: the ``robustrel`` command line."""

from robustrel.cli.commands import main

raise SystemExit(main())
