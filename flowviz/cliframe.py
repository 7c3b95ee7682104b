"""The module flowviz.base.cliframe, under its former name (the same module object)."""

import sys

from flowviz.base import cliframe

sys.modules[__name__] = cliframe
