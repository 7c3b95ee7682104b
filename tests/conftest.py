"""Test configuration in the spirit of py-pde's: floating-point errors raise,
matplotlib draws with Agg, a seeded ``rng`` fixture, slow tests behind --runslow."""

from __future__ import annotations

import os

# Small dense solves dominate the tests; OpenBLAS threads only fight each other
# (and numba's threads) on this 2-core machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

import numpy as np
import pytest


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run slow validations")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long validation, run with --runslow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip_slow = pytest.mark.skip(reason="slow validation: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)


@pytest.fixture(autouse=True)
def _numpy_errors_raise():
    """Floating-point errors (overflow, invalid, divide by zero) raise in numpy code."""
    with np.errstate(all="raise"):
        yield


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.fixture
def rng():
    """A seeded random generator: every test that draws numbers is reproducible."""
    return np.random.default_rng(20231213)


# -- real runs shared between test files (tests/test_validation.py; docs/model.md §14) ------
#: coarse free swimmer above the onset (paper: Sp = 4, mu_a = 5820), nonlocal hydrodynamics
BEATING_FREE = dict(Sp=4.0, mu_a=5820.0, Nf=41, Nh=80, dt=2e-3, save_every=5, perturbation=0.1)
#: time to the end of the beating runs: saturated by t ~ 6, then about 5 whole beats
BEATING_T_END = 22.0


def loaded_run(tmp_path_factory, name: str, params, t_end: float):
    """Run sperm.simulate of ``params`` to ``t_end`` into a run file of the session's
    temporary directory and return its Dataset loaded into memory (the uninterrupted
    reference of the resume tests)."""
    import sperm
    from sperm import io

    path = tmp_path_factory.mktemp(name) / "ref.nc"
    sperm.simulate(params, t_end, output=path, progress=False).close()
    with io.open_run(path) as ds:
        return ds.load()


def _real_run(tmp_path_factory, name: str, t_end: float, **fields):
    """Run sperm.simulate once into a run file of the session's temporary directory."""
    import sperm

    path = tmp_path_factory.mktemp("runs") / f"{name}.nc"
    sperm.simulate(sperm.Params(**fields), t_end, output=path, progress=False)
    return path


@pytest.fixture(scope="session")
def beating_free_run(tmp_path_factory):
    """Path of the run file of a free swimmer beating at Sp = 4, mu_a = 5820 (Nf 41, Nh 80)."""
    return _real_run(tmp_path_factory, "beating_free", BEATING_T_END, **BEATING_FREE)


@pytest.fixture(scope="session")
def beating_tethered_run(tmp_path_factory):
    """Path of the run file of the tethered (clamped) flagellum at the same parameters."""
    return _real_run(tmp_path_factory, "beating_tethered", BEATING_T_END,
                     **dict(BEATING_FREE, base="clamped"))


#: free swimmer just above the onset (paper's mode-1 example: Sp = 4, mu_a = 1749)
LOW_ACTIVITY = dict(BEATING_FREE, mu_a=1749.0)
LOW_ACTIVITY_T_END = 24.0


#: the article's mode-2 example (Fig. 4a(ii): Sp = 4, mu_a = 11928) from rest. Nf = 61 is
#: the coarsest grid that reaches it: at Nf = 41 the tip swings into the head during the
#: large transient beat (t = 6.3); the transient lasts about 16 tau0 (docs/model.md §15.3)
MODE_TWO = dict(Sp=4.0, mu_a=11928.0, Nf=61, Nh=80, dt=1e-3, save_every=20)
MODE_TWO_T_END = 36.0
MODE_TWO_TRANSIENT = 16.0


@pytest.fixture(scope="session")
def mode_two_run(tmp_path_factory):
    """Path of the run file of the free swimmer at Sp = 4, mu_a = 11928 (Nf 61, Nh 80)."""
    return _real_run(tmp_path_factory, "mode_two", MODE_TWO_T_END, **MODE_TWO)


@pytest.fixture(scope="session")
def low_activity_run(tmp_path_factory):
    """Path of the run file of the free swimmer at Sp = 4, mu_a = 1749 (Nf 41, Nh 80)."""
    return _real_run(tmp_path_factory, "low_activity", LOW_ACTIVITY_T_END, **LOW_ACTIVITY)
