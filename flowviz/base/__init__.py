"""The base of flowviz that the simulator stands on too (docs/architecture.md).

The Stokeslet and its gradient (``kernels``), period detection (``periodic``), the
run-file contract (``contract``) and its reader (``io``), the argument checks
(``checks``), lazy public names (``lazy``) and the command-line frame (``cliframe``):
one implementation each, imported by both ``sperm`` and ``flowviz``, importing nothing
above them. The triangle quadrature (flowviz.quadrature) belongs here too and joins
later. The old module paths (``flowviz.kernels`` and so on) are the same modules under
a second name.
"""
