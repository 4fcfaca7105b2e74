"""``python -m fwat_des``: the ``fwat-des`` command line."""

from .cli import main

raise SystemExit(main())
