"""The module flowviz.base.lazy, under its former name (the same module object)."""

import sys

from flowviz.base import lazy

sys.modules[__name__] = lazy
