"""A run file that describes itself (docs/dataset.md): the head's force and torque from
the file alone, files of the previous format, and the commit of the code that wrote it."""

from __future__ import annotations

import subprocess

import netCDF4
import numpy as np
import pytest
import xarray as xr

import sperm
from flowviz.runfile.contract import FORMAT_ATTR, FORMAT_VERSION, STATIC
from sperm import io
from sperm.io import provenance

SMALL = sperm.Params(Sp=4.0, mu_a=5820.0, Nf=21, Nh=80, save_every=4)


@pytest.fixture(scope="module")
def free_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("free") / "run.nc"
    sperm.simulate(SMALL, t_end=0.05, output=path, progress=False).close()
    return path


def file_balance(path, arms=None):
    """(F, T, scale) per record: the flagellum's plus the head's force and torque (about the
    lab origin) on the fluid, from the file's variables with xarray and numpy only:

        F = sum_i w_i f_f,i + sum_e a_e f_h,e,
        T = sum_i w_i x_i x f_f,i + sum_e a_e (x_c + R(head_angle) c_e) x f_h,e,

    w = s_weight, a = head_area, c = head_centroids (body frame) unless ``arms`` (Nh, 3)
    replaces them, x_c = head_center, R the rotation about e_z."""
    with xr.open_dataset(path) as ds:
        w, a = ds.s_weight.values, ds.head_area.values
        c = ds.head_centroids.values if arms is None else arms
        out = []
        for k in range(ds.sizes["time"]):
            rec = ds.isel(time=k)
            x, f_f, f_h = rec.x.values, rec.f_flagellum.values, rec.f_head.values
            th = float(rec.head_angle)
            rot = np.array([[np.cos(th), -np.sin(th), 0.0], [np.sin(th), np.cos(th), 0.0],
                            [0.0, 0.0, 1.0]])
            arm = rec.head_center.values + c @ rot.T
            force = w @ f_f + a @ f_h
            torque = w @ np.cross(x, f_f) + a @ np.cross(arm, f_h)
            out.append((force, torque, np.abs(w[:, None] * f_f).sum()))
    return out


def test_the_head_torque_from_the_file_alone_balances_the_flagellum(free_file):
    """The free swimmer is force- and torque-free: computed from the file's variables only,
    the head's force and torque balance the flagellum's to round-off; with the flat
    centroids (the vertices' means) or a vertex of each element as arms they do not."""
    # measured: |F|, |T| <= 3.3e-16 of sum_i w_i |f_f,i|; flat centroids 4.0e-4, vertices 2.1e-3
    for force, torque, scale in file_balance(free_file):
        assert scale > 1e-3  # the forces are not trivially zero
        assert np.abs(force).max() < 1e-14 * scale
        assert np.abs(torque).max() < 1e-14 * scale
    with xr.open_dataset(free_file) as ds:
        corners = ds.head_vertices.values[ds.head_triangles.values]
    for wrong in (corners.mean(axis=1), corners[:, 0]):
        worst = max(np.abs(t).max() / scale for _, t, scale in file_balance(free_file, wrong))
        assert worst > 1e-5, worst


def test_the_head_torque_from_the_file_is_the_package_s(free_file):
    """The file's head_centroids are the package's torque arms (HeadModel.centroids) and
    its head torque about the head's centre is HeadModel.net_torque of the body-frame
    tractions, rotated to the lab frame."""
    head = sperm.HeadModel(SMALL.head_semi_axes, SMALL.Nh)
    with xr.open_dataset(free_file) as ds:
        np.testing.assert_array_equal(ds.head_centroids.values, head.centroids)
        assert ds.head_centroids.attrs["units"] == "1"
        assert ds.head_centroids.attrs["nondimensional_units"] == "L"
        for k in (0, ds.sizes["time"] - 1):
            rec = ds.isel(time=k)
            th = float(rec.head_angle)
            rot = np.array([[np.cos(th), -np.sin(th), 0.0], [np.sin(th), np.cos(th), 0.0],
                            [0.0, 0.0, 1.0]])
            f_h, a, c = rec.f_head.values, ds.head_area.values, ds.head_centroids.values
            from_file = a @ np.cross(c @ rot.T, f_h)
            package = rot @ head.net_torque(f_h @ rot, point=np.zeros(3))
            np.testing.assert_allclose(from_file, package, rtol=0, atol=1e-14 * np.abs(
                a[:, None] * f_h).sum())


def version_1_file(path, monkeypatch, rng):
    """A run file of format 1: format 2 without head_centroids, as the writer of format 1
    wrote it (its STATIC without the variable, its version attribute 1)."""
    monkeypatch.setattr("sperm.io.writer.STATIC",
                        tuple(v for v in STATIC if v.name != "head_centroids"))
    monkeypatch.setattr("flowviz.runfile.contract.FORMAT_VERSION", 1)
    static = {"s": np.linspace(0.0, 1.0, SMALL.Nf), "s_weight": rng.random(SMALL.Nf),
              "head_vertices": rng.standard_normal((42, 3)),
              "head_triangles": rng.integers(0, 42, (80, 3)).astype(np.int32),
              "head_area": rng.random(80), "head_centroids": rng.standard_normal((80, 3))}
    records = [record(rng) for _ in range(3)]
    with io.RunWriter(path, SMALL, static, chunk_records=2) as w:
        for i, rec in enumerate(records):
            w.append(0.1 * i, rec, {"step": np.int64(i)})
    monkeypatch.undo()
    return static, records


def record(rng):
    from flowviz.runfile.contract import TIME_SERIES

    sizes = {"s": SMALL.Nf, "element": 80, "xyz": 3}
    return {v.name: rng.standard_normal([sizes[d] for d in v.dims[1:]]) for v in TIME_SERIES}


def test_a_file_of_format_1_is_read_and_resumed_as_format_2(tmp_path, monkeypatch):
    """Format 1 opens with every reader; resumed, its first flushes add head_centroids and
    the version to the file and its shadow, and every record stays."""
    rng = np.random.default_rng(3)
    path = tmp_path / "old.nc"
    static, records = version_1_file(path, monkeypatch, rng)
    with netCDF4.Dataset(path) as nc:
        assert nc.getncattr(FORMAT_ATTR) == 1
        assert "head_centroids" not in nc.variables
    with io.open_run(path) as ds:
        np.testing.assert_array_equal(ds.phi.values, [r["phi"] for r in records])
    assert io.run_progress(path) == (3, 0.2)
    assert io.read_attrs(path)[FORMAT_ATTR] == 1
    assert io.read_checkpoint(path)[1]["step"] == 2
    np.testing.assert_array_equal(io.state_at(path, 0.1).phi, records[1]["phi"])
    more = [record(rng) for _ in range(6)]
    with io.RunWriter(path, SMALL, static, resume=True) as w:
        for i, rec in enumerate(more):
            w.append(0.3 + 0.1 * i, rec, {"step": np.int64(3 + i)})
            if i % 2:
                w.flush()
    with io.open_run(path) as ds:
        assert ds.attrs[FORMAT_ATTR] == FORMAT_VERSION
        np.testing.assert_array_equal(ds.head_centroids.values, static["head_centroids"])
        np.testing.assert_array_equal(ds.phi.values, [r["phi"] for r in records + more])
    with pytest.raises(ValueError, match="head_area"):
        io.RunWriter(path, SMALL, {**static, "head_area": static["head_area"] + 1}, resume=True)


# -- the commit ----------------------------------------------------------------------------
def git(directory, *args):
    subprocess.run(["git", "-C", str(directory), "-c", "user.name=t", "-c", "user.email=t@t",
                    *args], check=True, capture_output=True)


@pytest.fixture
def clone(tmp_path):
    """A git clone tracking pkg/__init__.py, with an ignored installed copy inside it (a
    virtual environment in the clone) and a built copy outside it."""
    repo = tmp_path / "repo"
    (repo / "pkg").mkdir(parents=True)
    (repo / "pkg" / "__init__.py").write_text("")
    (repo / ".gitignore").write_text(".venv/\n")
    git(repo, "init", "-q")
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "first")
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    installed = repo / ".venv" / "site-packages" / "pkg"
    installed.mkdir(parents=True)
    (installed / "__init__.py").write_text("")
    return repo, head, installed


def test_the_commit_of_a_clone_and_of_an_installed_copy(clone, tmp_path):
    """In the clone: its HEAD. A copy inside it that the clone does not track: no commit of
    its own, but the one its build wrote. Outside any clone without a build record:
    "unknown"."""
    repo, head, installed = clone
    assert provenance.tracked_commit(repo / "pkg") == head
    assert provenance.package_commit(repo / "pkg") == head
    assert provenance.tracked_commit(installed) is None
    assert provenance.package_commit(installed) == "unknown"
    assert provenance.write_build_info(repo / "pkg", installed) == head
    assert provenance.package_commit(installed) == head
    tarball = tmp_path / "tarball" / "pkg"
    tarball.mkdir(parents=True)
    assert provenance.write_build_info(tarball, installed) is None  # kept, not overwritten
    assert provenance.package_commit(installed) == head
    assert provenance.package_commit(tarball) == "unknown"


def test_the_run_file_records_the_running_package_s_commit(free_file):
    with netCDF4.Dataset(free_file) as nc:
        assert nc.getncattr("git_commit") == provenance.package_commit(provenance.PACKAGE_DIR)
