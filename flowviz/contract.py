"""The module flowviz.base.contract, under its former name (the same module object)."""

import sys

from flowviz.base import contract

sys.modules[__name__] = contract
