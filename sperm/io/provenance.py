"""Provenance of a run file: the commit of the code, the history line, the time of
creation and the parameters a continued run changed (docs/dataset.md, global attributes).

The commit is the git HEAD of the source tree the package runs from when that tree is a
clone that tracks it (a checkout, an editable install), else the commit the build wrote
into ``sperm/_build_info.py`` (``pip install .`` from a clone: the installed copy is no
git tree; setup.py's build step calls :func:`write_build_info`), else "unknown" (a copy
built without git, e.g. from a tarball without ``.git``).

Only the standard library is imported at module level, so that setup.py can load this
file by its path at build time, before any dependency is installed.
"""

from __future__ import annotations

import datetime
import functools
import os
import runpy
import subprocess
import sys
from dataclasses import fields
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sperm.params import Params

__all__ = [
    "BUILD_INFO",
    "git_commit",
    "history_line",
    "now",
    "package_commit",
    "param_changes",
    "tracked_commit",
    "write_build_info",
]

#: the module the build writes into the installed package, holding GIT_COMMIT
BUILD_INFO = "_build_info.py"
#: the directory of the package ``sperm``
PACKAGE_DIR = Path(__file__).resolve().parent.parent


def _git(directory: Path, *args: str) -> str | None:
    """The stripped output of ``git -C directory args``, or None if git fails."""
    try:
        out = subprocess.run(["git", "-C", str(directory), *args], capture_output=True,
                             text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def tracked_commit(package_dir: str | os.PathLike) -> str | None:
    """HEAD of the git clone whose index tracks ``package_dir/__init__.py``, or None.

    None when git is missing, ``package_dir`` lies in no clone, or lies in one that does
    not track it (an installed copy in a virtual environment inside a clone: the clone's
    HEAD is not the installed code's commit).
    """
    package_dir = Path(package_dir)
    if _git(package_dir, "ls-files", "--error-unmatch", "__init__.py") is None:
        return None
    return _git(package_dir, "rev-parse", "HEAD")


def write_build_info(package_dir: str | os.PathLike, target_dir: str | os.PathLike) -> str | None:
    """Write ``target_dir/_build_info.py`` holding the commit of ``package_dir``'s clone.

    Called at build time with the source package and its copy in the build tree. Writes
    nothing, and returns None, when the source is no clone (:func:`tracked_commit`), so
    that a file already in the source (a tarball made from a clone) is kept.
    """
    commit = tracked_commit(package_dir)
    if commit is not None:
        Path(target_dir, BUILD_INFO).write_text(
            f'"""Written by the build (sperm.io.provenance.write_build_info)."""\n\n'
            f'GIT_COMMIT = "{commit}"\n')
    return commit


def package_commit(package_dir: str | os.PathLike) -> str:
    """The commit of the package at ``package_dir``: the HEAD of the clone that tracks it,
    else the GIT_COMMIT its build wrote (:data:`BUILD_INFO`), else "unknown"."""
    commit = tracked_commit(package_dir)
    info = Path(package_dir, BUILD_INFO)
    if commit is None and info.is_file():
        commit = runpy.run_path(str(info)).get("GIT_COMMIT")
    return str(commit) if commit else "unknown"


@functools.cache
def git_commit() -> str:
    """The commit of the running package ``sperm`` (:func:`package_commit`), the run
    file's ``git_commit``."""
    return package_commit(PACKAGE_DIR)


def now() -> str:
    """The current UTC time, ISO 8601 to the second (``date_created``, history lines)."""
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def history_line(action: str) -> str:
    """One line of the ``history`` attribute: time, ``action``, version and command."""
    from sperm import __version__

    command = " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv))
    return f"{now()}: {action} by sperm {__version__} ({command})"


def param_changes(old: Params, new: Params) -> list[str]:
    """Names of the Params fields whose values differ between ``old`` and ``new``."""
    return [f.name for f in fields(old) if getattr(old, f.name) != getattr(new, f.name)]
