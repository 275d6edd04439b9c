"""The metric definitions, re-exported from :mod:`kgnav.metrics` (their home in the base layer).

Environments and the training loop read them from :mod:`kgnav.metrics`; this name stays for users.
"""

from kgnav.metrics import *  # noqa: F403
from kgnav.metrics import METRICS, SPL_FLOOR, MetricSpec  # noqa: F401
from kgnav.metrics import __all__ as __all__
