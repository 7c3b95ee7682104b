"""The module flowviz.base.kernels, under its former name (the same module object)."""

import sys

from flowviz.base import kernels

sys.modules[__name__] = kernels
