"""Named presets: ``Params.preset`` and ``--preset`` of sperm run / sweep / hysteresis.

The "li2023" preset is the reading of the published article's unstated choices fitted to
its Figs. 6a-c (docs/notes/2026-12-24-calibration-li2023.md); the defaults stay the model
as written. Nothing here runs a simulation.
"""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from sperm import ParameterError, Params
from sperm.cli import main
from sperm.cli.run import add_param_options, params_fields
from sperm.params import PRESETS

LI2023 = {"eta": 0.126, "mu": 87.0, "zeta": 0.644, "head_semi_axes": (0.15, 0.075, 0.075)}


def test_li2023_holds_the_fitted_constants_and_leaves_the_rest_at_the_defaults():
    p = Params.preset("li2023", Sp=4, mu_a=6000)
    for name, value in LI2023.items():
        assert getattr(p, name) == value, name
    defaults = Params(Sp=4, mu_a=6000)
    for f in dataclasses.fields(Params):
        if f.name not in LI2023:
            assert getattr(p, f.name) == getattr(defaults, f.name), f.name
    # the defaults are the model as written, not the preset
    assert (defaults.eta, defaults.mu, defaults.zeta) == (0.14, 100.0, 0.4)


def test_explicit_fields_override_the_preset():
    p = Params.preset("li2023", Sp=4, mu_a=6000, eta=0.14, head_semi_axes=(0.1, 0.05, 0.05))
    assert p.eta == 0.14
    assert p.head_semi_axes == (0.1, 0.05, 0.05)
    assert p.mu == LI2023["mu"]
    assert p.zeta == LI2023["zeta"]


def test_unknown_preset_is_a_parameter_error_naming_the_valid_ones():
    with pytest.raises(ParameterError, match=r"preset = 'li2024' is not a known preset.*li2023"):
        Params.preset("li2024", Sp=4, mu_a=6000)


def parsed(*argv: str) -> dict:
    parser = argparse.ArgumentParser()
    add_param_options(parser)
    return params_fields(parser.parse_args(list(argv)))


def test_cli_preset_sets_defaults_that_options_and_config_override(tmp_path):
    assert parsed("--preset", "li2023") == {**PRESETS["li2023"]}
    fields = parsed("--preset", "li2023", "--eta", "0.2", "--head-semi-axes", "0.1,0.05,0.05")
    assert fields["eta"] == 0.2
    assert fields["head_semi_axes"] == [0.1, 0.05, 0.05]
    assert fields["mu"] == LI2023["mu"]
    config = tmp_path / "c.toml"
    config.write_text("[params]\nSp = 4\nmu_a = 1\nzeta = 0.5\n")
    fields = parsed("--preset", "li2023", "--config", str(config))
    assert fields["zeta"] == 0.5
    assert fields["eta"] == LI2023["eta"]
    assert parsed() == {}


@pytest.mark.parametrize("command", [
    ["run", "--Sp", "4", "--mu-a", "6000", "--t-end", "1", "-o", "{out}"],
    ["sweep", "--Sp", "4", "--mu-a", "6000", "--t-end", "1", "--out", "{out}"],
    ["hysteresis", "--Sp", "4", "--mu-a", "6000:7000:1000", "--beats", "2", "--out", "{out}"],
])
def test_cli_unknown_preset_exits_2_with_one_line_and_writes_nothing(command, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [a.replace("{out}", str(out)) for a in command] + ["--preset", "nope"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--preset" in err[0]
    assert "'nope'" in err[0]
    assert "li2023" in err[0]
    assert not out.exists()
