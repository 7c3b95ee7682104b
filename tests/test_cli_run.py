"""``sperm run``: options reach the model, the run file is written, bad input exits 2
with one line naming the parameter and no file is created."""

from __future__ import annotations

import numpy as np
import pytest

import sperm
from flowviz.runfile.contract import TIME_SERIES
from sperm import io
from sperm.cli import main

SMALL = ["--nf", "21", "--nh", "80", "--dt", "2e-3", "--save-every", "5"]


def run_cli(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_options_reach_the_run_and_the_file_matches_the_api(tmp_path, capsys):
    path = tmp_path / "run.nc"
    status, out, err = run_cli(
        capsys, "run", "--Sp", "3.5", "--mu-a", "4000", "--t-end", "0.2", "-o", path, *SMALL,
        "--seed", "3", "--mu", "90", "--zeta", "0.35", "--eta", "0.2", "--fbar", "1.8",
        "--D", "1e-4", "--epsilon", "0.01", "--perturbation", "0.02",
        "--head-semi-axes", "0.07,0.04,0.04", "--no-progress", "--flush-every", "3")
    assert status == 0, err
    want = sperm.Params(Sp=3.5, mu_a=4000.0, Nf=21, Nh=80, dt=2e-3, save_every=5, seed=3,
                        mu=90.0, zeta=0.35, eta=0.2, fbar=1.8, D=1e-4, epsilon=0.01,
                        perturbation=0.02, head_semi_axes=(0.07, 0.04, 0.04))
    n = round(0.2 / (2e-3 * 5)) + 1
    assert out.strip().splitlines()[-1].startswith(f"{path} holds {n} records up to t = 0.2")
    with io.open_run(path) as ds:
        assert sperm.Params.from_attrs(ds.attrs) == want
        api = sperm.simulate(want, 0.2, progress=False)
        for v in TIME_SERIES:
            np.testing.assert_array_equal(ds[v.name].values, api[v.name].values, err_msg=v.name)


def test_config_file_with_command_line_overrides(tmp_path, capsys):
    config = tmp_path / "run.toml"
    sperm.Params(Sp=2.0, mu_a=3000.0, Nf=21, Nh=80, dt=2e-3, save_every=5, mu=80.0,
                 base="clamped", hydrodynamics="local").to_toml(config)
    path = tmp_path / "run.nc"
    status, _, err = run_cli(capsys, "run", "--config", config, "--Sp", "5", "--t-end", "0.1",
                             "-o", path, "--no-progress")
    assert status == 0, err
    with io.open_run(path) as ds:
        p = sperm.Params.from_attrs(ds.attrs)
    assert p == sperm.Params(Sp=5.0, mu_a=3000.0, Nf=21, Nh=80, dt=2e-3, save_every=5,
                             mu=80.0, base="clamped", hydrodynamics="local")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--Sp", "-1", "--mu-a", "5820"], "Sp = -1.0 is outside its valid range (0, inf)"),
        (["--Sp", "4", "--mu-a", "5820", "--nh", "100"], "Nh = 100 is not an offered"),
        (["--Sp", "4", "--mu-a", "5820", "--base", "hinged"], "base = 'hinged' is not one of"),
        (["--Sp", "4", "--mu-a", "5820", "--dt", "0.5"], "dt = 0.5 is outside its valid range"),
        (["--Sp", "4", "--mu-a", "x"], "--mu-a: 'x' is not a number"),
        (["--Sp", "4"], "missing required parameter(s) ['mu_a']"),
        (["--Sp", "4", "--mu-a", "1", "--flush-every", "0"], "--flush-every = 0 must be"),
        (["--Sp", "4", "--mu-a", "1", "--t-end", "-1"], "--t-end = -1 must be > 0"),
        (["--Sp", "4", "--mu-a", "1", "--t-end", "1e9"], "not enough disk space"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_file(tmp_path, capsys, argv, message):
    path = tmp_path / "run.nc"
    if "--t-end" not in argv:
        argv = [*argv, "--t-end", "1"]
    status, _, err = run_cli(capsys, "run", *argv, "-o", path, "--no-progress")
    assert status == 2
    assert err.count("\n") == 1
    assert err.startswith("sperm run: error: ")
    assert message in err
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []


def test_bad_config_key_is_named(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text("[params]\nSp = 4.0\nmu_a = 1.0\nviscosity = 1e-3\n")
    status, _, err = run_cli(capsys, "run", "--config", config, "--t-end", "1",
                             "-o", tmp_path / "run.nc")
    assert status == 2
    assert "unknown parameter(s) ['viscosity']" in err
    assert not (tmp_path / "run.nc").exists()


def test_existing_output_needs_overwrite_and_unwritable_paths_fail(tmp_path, capsys):
    path = tmp_path / "run.nc"
    path.write_bytes(b"precious")
    argv = ["run", "--Sp", "4", "--mu-a", "5820", "--t-end", "0.05", *SMALL, "--no-progress"]
    status, _, err = run_cli(capsys, *argv, "-o", path)
    assert status == 2
    assert "exists; pass --overwrite" in err
    assert path.read_bytes() == b"precious"
    status, _, err = run_cli(capsys, *argv, "-o", path, "--overwrite")
    assert status == 0, err
    assert io.run_progress(path)[0] == round(0.05 / 0.01) + 1
    status, _, err = run_cli(capsys, *argv, "-o", tmp_path / "no" / "dir" / "run.nc")
    assert status == 2
    assert "does not exist" in err


def test_help_shows_the_params_defaults(capsys):
    """`sperm run --help` names each option's default, the one sperm.Params uses."""
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    p = sperm.Params(Sp=4, mu_a=5820)
    for option, value in (("--dt", f"{p.dt:g}"), ("--tol", f"{p.tol:g}"),
                          ("--save-every", str(p.save_every)), ("--scheme", p.scheme),
                          ("--nh", str(p.Nh))):
        after = text[text.index(f"{option} {option.lstrip('-').upper().replace('-', '_')} "):]
        assert f"(default {value})" in after[:400], (option, after[:400])


def parse_command(command: str):
    """The program and the parsed arguments of a stored ``sperm ...`` command."""
    import argparse
    import importlib
    import shlex

    words = shlex.split(command)
    assert words[0] == "sperm", command
    parser = argparse.ArgumentParser(prog="sperm")
    importlib.import_module(f"sperm.cli.{words[1]}").add_parser(parser.add_subparsers())
    return words, parser.parse_args(words[1:])


def explicit_flags(words) -> set[str]:
    """The sperm.Params options a command does not give (it relies on their defaults)."""
    from sperm.cli.run import CHOICE_OPTIONS, PARAM_OPTIONS

    flags = {flag for flag, *_ in PARAM_OPTIONS + CHOICE_OPTIONS} | {"--head-semi-axes"}
    return flags - set(words) - {"--mu-a-end"}  # the ramp's end: None unless a ramp is set


def test_the_run_file_records_the_command_that_remakes_it(tmp_path, capsys):
    """The ``command`` attribute lists every parameter explicitly (the values of the run,
    not the defaults of the day); run again with only -o changed, it remakes the file's
    records bit for bit."""
    from sperm.cli.run import params_fields

    path = tmp_path / "run.nc"
    status, _, err = run_cli(capsys, "run", "--Sp", "3.5", "--mu-a", "4000", "--t-end", "0.2",
                             "-o", path, *SMALL, "--zeta", "0.35", "--no-progress")
    assert status == 0, err
    with io.open_run(path) as ds:
        command = ds.attrs["command"]
        stored = sperm.Params.from_attrs(ds.attrs)
    words, args = parse_command(command)
    assert explicit_flags(words) == set(), command
    assert sperm.Params.from_dict({**params_fields(args), "Sp": float(args.Sp),
                                   "mu_a": float(args.mu_a)}) == stored
    assert float(args.t_end) == 0.2
    assert args.output == str(path)
    again = tmp_path / "again.nc"
    words[words.index("-o") + 1] = str(again)
    status, _, err = run_cli(capsys, *words[1:], "--no-progress")
    assert status == 0, err
    with io.open_run(path) as a, io.open_run(again) as b:
        for v in TIME_SERIES:
            np.testing.assert_array_equal(a[v.name].values, b[v.name].values, err_msg=v.name)


@pytest.mark.parametrize("value", [0.1 + 0.2, 1e-3, 2.5e-3, 14000.0, 61, 4.8313, 1 / 3, 1e20])
def test_a_command_value_parses_back_exactly(value):
    from sperm.cli._args import parse_float
    from sperm.cli.run import option_value

    assert parse_float(option_value(value), "--x") == value


@pytest.mark.parametrize("program", ["sperm", "flowviz"])
def test_every_subcommand_prints_its_help(program, capsys):
    """`PROGRAM COMMAND --help` exits 0 for every sub-command (a help string that argparse
    cannot format, e.g. a bare "%", fails here and not in a user's terminal)."""
    import importlib

    cli = importlib.import_module(f"{program}.cli")
    for command in cli.COMMANDS:
        with pytest.raises(SystemExit) as exit_info:
            cli.main([command, "--help"])
        assert exit_info.value.code == 0, command
        assert "usage:" in capsys.readouterr().out, command
