"""``python -m quadtrack``."""

from quadtrack.cli import main

raise SystemExit(main())
