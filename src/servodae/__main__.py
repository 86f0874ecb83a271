"""``python -m servodae`` is the ``servodae`` command."""

from .cli.main import main

raise SystemExit(main())
