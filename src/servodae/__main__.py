"""``python -m servodae`` is the ``servodae`` command."""

from .cli import main

raise SystemExit(main())
