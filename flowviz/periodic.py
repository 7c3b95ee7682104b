"""The module flowviz.base.periodic, under its former name (the same module object)."""

import sys

from flowviz.base import periodic

sys.modules[__name__] = periodic
