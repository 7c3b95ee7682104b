"""The build step that records the git commit in the installed package.

``pip install .`` from a clone installs a copy that is no git tree, so the commit a run
file records (``git_commit``) is written at build time into the copy's
``sperm/_build_info.py`` (sperm.io.provenance.write_build_info), and into the tree of a
source distribution made from a clone, which keeps it. Everything else is in
pyproject.toml.
"""

import importlib.util
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

ROOT = Path(__file__).resolve().parent


def _provenance():
    """sperm/io/provenance.py loaded by its path (the package's dependencies are not
    installed at build time; the module needs only the standard library)."""
    path = ROOT / "sperm" / "io" / "provenance.py"
    spec = importlib.util.spec_from_file_location("_sperm_provenance", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class BuildPy(build_py):
    """build_py that writes the commit into the built package (not for an editable
    install, which runs from the clone and reads its HEAD)."""

    def run(self):
        super().run()
        if not getattr(self, "editable_mode", False):
            target = Path(self.build_lib, "sperm")
            target.mkdir(parents=True, exist_ok=True)
            _provenance().write_build_info(ROOT / "sperm", target)


class Sdist(sdist):
    """sdist whose tree holds the commit, so that a wheel built from it records it."""

    def make_release_tree(self, base_dir, files):
        super().make_release_tree(base_dir, files)
        _provenance().write_build_info(ROOT / "sperm", Path(base_dir, "sperm"))


setup(cmdclass={"build_py": BuildPy, "sdist": Sdist})
