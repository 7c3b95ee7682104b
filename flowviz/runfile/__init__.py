"""The run file and the argument checks that ``sperm`` and ``flowviz`` share
(docs/architecture.md, docs/dataset.md).

The run file's contract, variables, attributes, units and conventions
(``contract``), its reader for flows (``reader``), the period detection of a
recorded series (``periodic``), the argument validators (``checks``) and the lazy
public names of a package's ``__init__`` (``lazy``): plain numpy/xarray, no numba,
importing nothing from ``sperm`` nor from the rest of flowviz. Import the modules
themselves; this package re-exports nothing.
"""
