"""Analyses of runs: stability, beat metrics, PCA, energy and efficiency, synchronisation.

``analyze(ds)`` (sperm.analysis.metrics) returns the paper's metrics of a run as
a flat dict (docs/model.md §10); the parts live in ``beat``, ``pca`` and
``energy``, the linear stability in ``stability`` (§9), the phases, locking and
Adler fit of several beating bodies in ``sync``. Names are imported lazily so that
importing one analysis does not import the others.
"""

from __future__ import annotations

from flowviz.runfile.lazy import lazy_exports

#: public name -> module that defines it
_LAZY = {
    "amplitude_drift": "sperm.analysis.metrics",
    "analyze": "sperm.analysis.metrics",
    "analyze_run": "sperm.analysis.metrics",
    "RunAnalysis": "sperm.analysis.metrics",
    "curvature_pca": "sperm.analysis.pca",
    "energy_budget": "sperm.analysis.energy",
    "head_axial_drag": "sperm.analysis.energy",
    "head_path": "sperm.analysis.beat",
    "travelling_wave": "sperm.analysis.beat",
    "fit_adler": "sperm.analysis.sync",
    "hilbert_phase": "sperm.analysis.sync",
    "locked_state": "sperm.analysis.sync",
    "noise_statistics": "sperm.analysis.sync",
    "phase_difference": "sperm.analysis.sync",
}

__all__ = list(_LAZY)


__getattr__, __dir__ = lazy_exports("sperm.analysis", _LAZY, globals())
