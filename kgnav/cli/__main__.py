"""``python -m kgnav.cli``."""

from kgnav.cli import entry

entry()
