"""The repository holds what it names: every repository path that README.md, docs/**/*.md,
gallery/*.py and tests/*.py mention (gallery/data/*.nc, docs/..., benchmarks/..., tests/...,
sperm/..., flowviz/...; and the gallery's ``DATA / "name"``) is a file or folder of the
repository, tracked by git where the tests run in a clone (a file that .gitignore
swallows exists on its author's disk only: gallery/data/sweep_rest.nc was such a file)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: a repository path: a top-level folder of the repository, then names and slashes
PATH = re.compile(r"(?<![\w/.-])((?:gallery|docs|benchmarks|tests|sperm|flowviz|\.ci)/[\w./-]*\w)"
                  r"(?![\w*{])")  # a glob (published_fig*.csv, fig{2,5}.csv) names no one file
#: the gallery's stored data, named as DATA / "file"
DATA = re.compile(r"""DATA\s*/\s*["']([\w.-]+)["']""")
#: folders that commands write into (not in the repository)
OUTPUTS = ("gallery/output", "benchmarks/results", "demo-output")
#: files the build writes into an installed copy (ignored by git, .gitignore)
BUILT = ("sperm/_build_info.py",)


def _sources() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")),
            *sorted((ROOT / "gallery").glob("*.py")), *sorted((ROOT / "tests").glob("*.py"))]


def _repository() -> tuple[set[str], set[str]]:
    """(files, folders) of the repository: git's tracked files in a clone, else the disk's."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                                check=True, text=True).stdout.split("\0")
        files = {f for f in listed if f and (ROOT / f).exists()}
    except (OSError, subprocess.CalledProcessError):
        files = {str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()}
    folders = {str(parent) for f in files for parent in Path(f).parents}
    return files, folders


def named_paths(text: str, *, gallery: bool = False, note: bool = False) -> set[str]:
    """The repository paths that ``text`` names (module docstring); ``gallery``: a gallery
    script's, whose DATA / "name" count too. Left out: output folders, and in a dated
    note (docs/notes/, ``note``) the code paths, which keep the names of their date (each
    note says so at its top)."""
    names = {m.group(1).rstrip(".") for m in PATH.finditer(text)}
    if gallery:
        names |= {f"gallery/data/{m.group(1)}" for m in DATA.finditer(text)}
    names = {n for n in names if not n.startswith(OUTPUTS) and n not in BUILT}
    if note:
        names = {n for n in names if not n.startswith(("sperm/", "flowviz/"))}
    return names


def _named(source: Path) -> set[str]:
    return named_paths(source.read_text(), gallery=source.parent.name == "gallery",
                       note="notes" in source.relative_to(ROOT).parts)


def missing(names: set[str], files: set[str], folders: set[str]) -> list[str]:
    """The ``names`` that the repository lacks (a name inside a module,
    gallery/_common.setup, is its module's)."""
    return [n for n in sorted(names) if n not in files and n not in folders
            and re.sub(r"\.\w+$", ".py", n) not in files]


@pytest.mark.parametrize("source", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_path_named_is_in_the_repository(source):
    files, folders = _repository()
    assert missing(_named(source), files, folders) == []


def test_the_check_sees_the_gallery_data_and_a_missing_file():
    """The gallery's stored data are named (and tracked), and a named file or folder that
    the repository lacks is reported, outputs and module names not: the check can fail."""
    files, folders = _repository()
    named = set().union(*(_named(s) for s in _sources()))
    for data in ("sweep_rest.nc", "loop_Sp4.nc", "loop_Sp2_6_8.nc", "clamped_2019.nc"):
        assert f"gallery/data/{data}" in named
        assert f"gallery/data/{data}" in files
    absent, old = "gallery/data/" + "absent.nc", "flowviz/" + "base"
    text = (f"See {absent} and {old}/, gallery/_common.setup, not demo-output/run.nc or "
            'gallery/output/sweep/. DATA / "sweep_rest.nc"')
    assert missing(named_paths(text), files, folders) == [old, absent]
    assert missing(named_paths(text, note=True), files, folders) == [absent]
    assert "gallery/data/sweep_rest.nc" in named_paths(text, gallery=True)
