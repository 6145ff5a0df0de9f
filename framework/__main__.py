"""``python -m robustrel``: the ``robustrel`` command line."""

from robustrel.cli.interrupts import guard_start

guard_start()  # Ctrl-C from here on: one line and exit 130, never a traceback

from robustrel.cli import main  # noqa: E402 (after the guard)

raise SystemExit(main())
