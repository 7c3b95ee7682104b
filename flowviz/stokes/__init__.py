"""The Stokes numerics that ``sperm`` and ``flowviz`` both stand on (docs/architecture.md).

The Stokeslet and its dense matrix (``stokeslet``), its sums and their gradient
(``sums``; their compiled per-target sums ``pair_sums``, loops over targets
``target_loops``, the CPU's double kernel ``kernel_choice`` and the building blocks of
near-field loops ``blocks``), the triangle rules and the near-singular rule on flat and
curved elements (``quadrature``), their names and settings without numba (``rules``),
the single layer of a triangulated surface (``single_layer``, its near field
``near_field``) and the spheroid mesh of the head (``mesh``): one implementation
each, importing nothing from ``sperm`` nor from flowviz's upper floor (only
flowviz.runfile's argument checks). Import the modules themselves; this package
re-exports nothing, so that importing it loads no numba.
"""
