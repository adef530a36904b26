"""The parameter table (vdbmold/params.py): one entry per parameter makes the CLI option, the
name a --config file may give, the validation and the report's row."""

import pytest

from vdbmold import cli, params
from vdbmold.errors import InputError
from vdbmold.io import configfile
from vdbmold.report.sections import parameter_rows


@pytest.fixture
def new_parameter(monkeypatch):
    """A parameter added to the table as a new one would be: one entry."""
    p = params.Param(
        "sprue_taper", "float", 2.0, "taper of the sprue, for a test", "parts", "deg", lo=0, hi=10, metavar="DEG"
    )
    monkeypatch.setattr(params, "PARAMETERS", [*params.PARAMETERS, p])
    return p


def test_a_new_entry_is_an_option_a_file_key_a_checked_value_and_a_report_row(new_parameter, tmp_path, capsys):
    # the command line: an option with its help, in design, compare and batch
    ap = cli.build_parser()
    for command in ("design", "compare", "batch"):
        assert "--sprue-taper" in ap.subcommands[command].format_help()
    assert "--sprue-taper" not in ap.subcommands["info"].format_help()
    args = ap.parse_args(["design", "m.stl", "-o", "out", "--sprue-taper", "3.5"])
    assert cli.design_params(args)["sprue_taper"] == 3.5
    assert cli.design_params(ap.parse_args(["design", "m.stl", "-o", "out"]))["sprue_taper"] == 2.0  # the default
    # a --config file, under either spelling, and the command line over it
    f = tmp_path / "mold.toml"
    f.write_text("sprue-taper = 4.0\n")
    assert configfile.read(f) == {"sprue_taper": 4.0}
    args = ap.parse_args(["design", "m.stl", "-o", "out", "--config", str(f)])
    assert cli.design_params(args)["sprue_taper"] == 4.0
    args = ap.parse_args(["design", "m.stl", "-o", "out", "--config", str(f), "--sprue-taper", "1"])
    assert cli.design_params(args)["sprue_taper"] == 1.0
    # validation: its range and type, with its name in the message
    with pytest.raises(InputError, match=r"--sprue-taper must be in \[0, 10\], got 11"):
        params.validate({"sprue_taper": 11})
    with pytest.raises(InputError, match="--sprue-taper must be a number"):
        params.validate({"sprue_taper": "steep"})
    # the report's parameter table: its unit and meaning
    assert ["sprue_taper", "2.0", "deg", "taper of the sprue, for a test"] in parameter_rows({"sprue_taper": 2.0})


def test_every_parameter_has_a_valid_default_help_and_group():
    seen = set()
    for p in params.PARAMETERS:
        assert p.name not in seen and p.name.isidentifier()
        seen.add(p.name)
        assert p.help and p.group in params.GROUPS and p.kind in ("float", "int", "bool", "choice", "memory", "ratio")
        assert p.default is None or params.validate({p.name: p.default})[p.name] == p.default
        if p.kind == "choice":
            assert p.default is None or p.default in p.choices
    assert params.validate({}) == params.defaults()


def test_exclusive_options_override_both_from_a_file():
    got = params.resolve({"voxel_size": 2.0}, {"resolution": 90, "silicone_thickness": 11.0})
    assert got == {"voxel_size": 2.0, "silicone_thickness": 11.0}
    got = params.resolve({"units": "cm"}, {"size": 120.0})
    assert got == {"units": "cm"}
    with pytest.raises(InputError, match="not both"):
        params.validate({"size": 120.0, "units": "cm"})


@pytest.mark.parametrize(
    "given,match",
    [
        ({"resolution": 3}, r"--resolution must be in \[8, 2000\]"),
        ({"seed": 1.5}, "--seed must be a whole number"),
        ({"membranes": "yes"}, "--membranes must be true or false"),
        ({"hull_split": "random"}, "--hull-split must be one of greedy, region-grow, normal\\+distance"),
        ({"tilt_deg": 50}, r"tilt-deg must be in \[0, 45\]"),
        ({"max_memory": "lots"}, "--max-memory must be a size"),
        ({"epsilon": float("nan")}, "--epsilon must be finite"),
        ({"silicone_thickness": 0}, r"--silicone-thickness must be in \(0, inf\]"),
        ({"flange_width": 5, "bolt_diameter": 4}, "flange-width must be at least"),
        ({"no_such": 1}, "unknown parameter"),
    ],
)
def test_bad_values_name_the_parameter_and_the_constraint(given, match):
    with pytest.raises(InputError, match=match):
        params.validate(given)
