"""The module flowviz.base.checks, under its former name (the same module object)."""

import sys

from flowviz.base import checks

sys.modules[__name__] = checks
