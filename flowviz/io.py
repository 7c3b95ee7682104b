"""The module flowviz.base.io, under its former name (the same module object)."""

import sys

from flowviz.base import io

sys.modules[__name__] = io
