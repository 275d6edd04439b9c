"""``python -m kgnav.cli``."""

from kgnav.cli import main

raise SystemExit(main())
