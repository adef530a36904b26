"""The parameter table (vdbmold/params.py): one entry per parameter makes the CLI option, the
name a --config file may give, the validation and the report's row."""

import numpy as np
import pytest

from vdbmold import cli, params, pipeline
from vdbmold.errors import InputError
from vdbmold.io import configfile
from vdbmold.io.design_json import printer_section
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
        assert (
            p.help
            and p.group in params.GROUPS
            and p.kind in ("float", "int", "bool", "choice", "memory", "ratio", "bed", "path")
        )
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
        ({"bed": "0x210x220"}, "--bed: every side of the bed must be a positive length"),
        ({"bed": "-250x210x220"}, "--bed: every side of the bed must be a positive length"),
        ({"bed": "250x210"}, "--bed must be the bed's width x depth x height in mm"),
        ({"bed": "wide"}, "--bed must be the bed's width x depth x height in mm"),
        ({"nozzle": 0}, r"--nozzle must be in \(0, 5\]"),
        ({"nozzle": -0.4}, r"--nozzle must be in \(0, 5\]"),
        ({"nozzle": "fine"}, "--nozzle must be a number"),
        ({"min_wall": 0.3}, r"--min-wall \(0.3 mm\) is below the nozzle width \(0.4 mm\)"),
        ({"min_wall": 0.5, "nozzle": 0.6}, r"--min-wall \(0.5 mm\) is below the nozzle width \(0.6 mm\)"),
        ({"clearance": 0}, r"--clearance must be in \(0, 2\]"),
        ({"shrinkage": -1}, r"--shrinkage must be in \[0, 20\)"),
        ({"slicer": ""}, "--slicer must be a file name"),
    ],
)
def test_bad_values_name_the_parameter_and_the_constraint(given, match):
    with pytest.raises(InputError, match=match):
        params.validate(given)


def test_the_printer_parameters_and_their_defaults():
    p = params.validate({})
    assert p["bed"] == (250.0, 210.0, 220.0) and p["nozzle"] == 0.4 and p["clearance"] == 0.2
    assert p["min_wall"] is None and params.min_wall(p) == pytest.approx(0.8)  # two nozzle widths
    assert params.min_wall(params.validate({"nozzle": 0.6})) == pytest.approx(1.2)
    assert params.min_wall(params.validate({"min_wall": 0.5})) == 0.5
    # the bed as the command line, a TOML file or a design.json (a list) gives it
    for given in ("300x300x400", "300 X 300 x 400", [300, 300, 400], (300.0, 300.0, 400.0)):
        assert params.validate({"bed": given})["bed"] == (300.0, 300.0, 400.0)
    assert params.cavity_scale(params.validate({"shrinkage": 2.0})) == pytest.approx(1 / 0.98)
    ap = cli.build_parser()
    args = ap.parse_args(["design", "m.stl", "-o", "out", "--bed", "180x180x180", "--nozzle", "0.6", "--slice"])
    got = cli.design_params(args)
    assert got["bed"] == (180.0, 180.0, 180.0) and got["nozzle"] == 0.6 and got["slice"] is True
    assert "printer" in ap.subcommands["design"].format_help().lower()
    assert ["bed", "250 x 210 x 220", "mm", params.describe("bed")[1]] in parameter_rows({"bed": [250, 210, 220]})


def test_a_bad_printer_is_one_line_and_exit_2_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    for bad in (["--bed", "0x210x220"], ["--nozzle", "0"], ["--min-wall", "0.2"], ["--bed", "250x210"]):
        assert cli.main(["design", "data/trefoil_tube.stl", "-o", str(out), *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("vdbmold: error: --")
    assert not out.exists()


def test_shrinkage_scales_the_object_so_the_cured_cast_has_the_size_asked():
    plain = pipeline.run("data/trefoil_tube.stl", {"size": 100.0}, stages=("load",))
    shrunk = pipeline.run("data/trefoil_tube.stl", {"size": 100.0, "shrinkage": 2.0}, stages=("load",))
    a, b = (np.ptp(d.mesh.vertices, axis=0) for d in (plain, shrunk))
    assert a.max() == pytest.approx(100.0) and b == pytest.approx(a / 0.98)  # cured: 2 % smaller, 100 mm
    assert any("--shrinkage 2 %" in n for n in shrunk.notes)
    sec = printer_section(shrunk.params)
    assert sec["shrinkage_pct"] == 2.0 and sec["cavity_scale"] == pytest.approx(1 / 0.98)
    assert sec["bed_mm"] == [250.0, 210.0, 220.0] and sec["min_wall_mm"] == pytest.approx(0.8)
