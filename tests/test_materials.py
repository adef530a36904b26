"""What a maker buys (vdbmold/parts/materials.py): grams of part A and B with the allowance, the
filament, the costs; the mix ratios and prices as parameters, from the command line and a file."""

import json

import pytest

from tests.conftest import DEFAULT_MODEL, run_cli
from vdbmold import config, params
from vdbmold.errors import InputError
from vdbmold.io import configfile
from vdbmold.parts import materials


def test_grams_of_part_a_and_b_with_the_allowance():
    m = materials.mix(100.0, 1.15, [10.0, 1.0], allowance=0.1)
    assert m["g"] == pytest.approx(115.0)
    assert m["mix_ml"] == pytest.approx(110.0)
    assert m["mix_g"] == pytest.approx(126.5)
    assert m["part_a_g"] == pytest.approx(115.0)  # 126.5 * 10 / 11
    assert m["part_b_g"] == pytest.approx(11.5)
    m = materials.mix(318.0, 1.10, [1.0, 1.0])  # the configured allowance, 10 %
    assert m["part_a_g"] == pytest.approx(m["part_b_g"]) == pytest.approx(318 * 1.10 * (1 + config.MIX_ALLOWANCE) / 2)
    assert materials.mix(None, 1.1, [1, 1])["part_a_g"] is None


def test_filament_of_the_mold_and_the_costs():
    vols = {"shell_1": 100.0, "shell_2": 50.0, "metamold_1": 30.0, "metamold_1_plate": 10.0, "pin_0": 1.0}
    g = materials.filament_grams(vols, 1.24)
    assert g == pytest.approx(181.0 * 1.24)  # the plate is the block's alternative: not counted
    assert materials.filament_grams({}, 1.24) is None
    assert materials.cost(250.0, 20.0) == pytest.approx(5.0)
    assert materials.cost(250.0, None) is None and materials.cost(None, 20.0) is None
    p = dict(params.defaults(), mix_ratio=[10.0, 1.0], silicone_price=30.0, resin_price=25.0, filament_price=20.0)
    s = materials.summary({1: 100.0, 2: 200.0}, 50.0, 500.0, p)
    sil_g = 300.0 * p["silicone_density"] * 1.1
    assert s["silicone"]["mix_g"] == pytest.approx(sil_g)
    assert s["silicone"]["part_a_g"] == pytest.approx(sil_g * 10 / 11)
    assert [x["piece"] for x in s["silicone"]["pieces"]] == [1, 2]
    assert s["cost"]["mold_silicone"] == pytest.approx(sil_g / 1000 * 30)
    assert s["cost"]["mold_filament"] == pytest.approx(10.0)
    assert s["cost"]["mold"] == pytest.approx(sil_g / 1000 * 30 + 10.0)
    assert s["cost"]["cast_resin"] == pytest.approx(50.0 * p["resin_density"] * 1.1 / 1000 * 25)
    assert s["filament"]["upper_bound"] is True
    # no prices: no costs; another source of the filament's grams (a slicer) is not an upper bound
    s = materials.summary({1: 100.0, 2: 200.0}, 50.0, 400.0, params.defaults(), filament_source="the slicer")
    assert set(s["cost"].values()) == {None}
    assert s["filament"] == dict(s["filament"], g=400.0, upper_bound=False, source="the slicer")


@pytest.mark.parametrize(
    "given, want",
    [
        ("1:1", [1.0, 1.0]),
        ("10:1", [10.0, 1.0]),
        (" 1.5 : 1 ", [1.5, 1.0]),
        ("100/7", [100.0, 7.0]),
        ([10, 1], [10.0, 1.0]),
        ((2, 3), [2.0, 3.0]),
    ],
)
def test_a_mix_ratio_is_two_positive_numbers(given, want):
    assert params.validate({"mix_ratio": given})["mix_ratio"] == want
    assert params.validate({"resin_mix_ratio": given})["resin_mix_ratio"] == want


@pytest.mark.parametrize("bad", ["1", "1:0", "-1:1", "a:b", "1:2:3", "", "inf:1", "nan:1", [1], [1, True], 5, None])
def test_a_bad_mix_ratio_is_one_clear_error(bad):
    if bad is None:  # not set: the default
        assert params.validate({"mix_ratio": bad})["mix_ratio"] == [1.0, 1.0]
        return
    with pytest.raises(InputError, match=r"--mix-ratio must be two positive numbers A:B"):
        params.validate({"mix_ratio": bad})


def test_prices_are_unset_by_default_and_never_negative():
    v = params.validate({})
    assert v["silicone_price"] is None and v["resin_price"] is None and v["filament_price"] is None
    assert v["mix_ratio"] == [1.0, 1.0] and v["filament_density"] == 1.24
    assert params.validate({"silicone_price": 0})["silicone_price"] == 0
    for name in ("silicone_price", "resin_price", "filament_price"):
        with pytest.raises(InputError, match="--" + name.replace("_", "-")):
            params.validate({name: -1})


def test_the_config_file_gives_the_ratios_and_prices(tmp_path):
    t = tmp_path / "m.toml"
    t.write_text('mix-ratio = "10:1"\nresin_mix_ratio = [2, 1]\nsilicone-price = 30\nfilament-price = 19.5\n')
    v = params.validate(params.resolve({}, configfile.read(t)))
    assert v["mix_ratio"] == [10.0, 1.0] and v["resin_mix_ratio"] == [2.0, 1.0]
    assert v["silicone_price"] == 30 and v["filament_price"] == 19.5 and v["resin_price"] is None
    # a design.json keeps a ratio as [A, B]: read back, the same
    j = tmp_path / "design.json"
    j.write_text(json.dumps({"parameters": dict(v)}))
    assert params.validate(configfile.read(j)) == v
    # the command line over the file
    assert params.validate(params.resolve({"mix_ratio": "1:1"}, configfile.read(t)))["mix_ratio"] == [1.0, 1.0]
    # a list for any other parameter is still refused, and a bad ratio in a file too
    t.write_text("silicone-price = [1, 2]\n")
    with pytest.raises(InputError, match="single value"):
        configfile.read(t)
    t.write_text('mix-ratio = "1:-1"\n')
    with pytest.raises(InputError, match="--mix-ratio must be two positive numbers"):
        params.validate(configfile.read(t))


@pytest.mark.parametrize(
    "args, what",
    [
        (["--mix-ratio", "1:0"], "--mix-ratio"),
        (["--resin-mix-ratio", "x"], "--resin-mix-ratio"),
        (["--silicone-price", "-2"], "--silicone-price"),
        (["--filament-price", "-0.5"], "--filament-price"),
    ],
)
def test_bad_materials_on_the_command_line_exit_2_in_one_line(tmp_path, args, what):
    out = tmp_path / "o"
    r = run_cli("design", DEFAULT_MODEL, "-o", out, *args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and what in lines[0], r.stderr
    assert not out.exists()


def test_help_says_the_default_ratio_and_the_interface():
    r = run_cli("design", "--help")
    text = " ".join(r.stdout.split())
    assert "--mix-ratio A:B" in text and "(default 1:1)" in text
    assert "--silicone-price PRICE" in text
    assert "convex hull offset by r" not in text  # the interface chosen, not the hull alone


def test_the_default_design_states_the_grams_and_the_shopping_list(default_design):
    out, _ = default_design
    doc = json.loads((out / "design.json").read_text())
    m = doc["materials"]
    assert doc["parameters"]["mix_ratio"] == [1.0, 1.0]
    ins = (out / "INSTRUCTIONS.md").read_text()
    assert "## What to buy" in ins
    for p in m["silicone"]["pieces"]:
        ml = doc["parts"][f"silicone_{p['piece']}"]["silicone_ml"]
        # design.json rounds grams to 0.1 g
        assert p["mix_g"] == pytest.approx(
            ml * doc["parameters"]["silicone_density"] * (1 + config.MIX_ALLOWANCE), abs=0.051
        )
        assert p["part_a_g"] == pytest.approx(p["mix_g"] / 2, abs=0.051)
        assert f"Weigh {p['part_a_g']:.0f} g of part A and {p['part_b_g']:.0f} g of part B" in ins
    assert m["resin"]["ml"] == pytest.approx(doc["fabrication"]["resin_ml"], abs=0.051)
    # the filament: the printing estimate of what is printed (walls and infill), less than solid plastic
    prints = {n: e["print_volume_cm3"] for n, e in doc["parts"].items() if "print_volume_cm3" in e}
    assert m["filament"]["g"] == pytest.approx(doc["printing"]["total"]["filament_g"], abs=0.051)
    assert m["filament"]["source"] == materials.PRINTING_ESTIMATE and not m["filament"]["upper_bound"]
    assert 0 < m["filament"]["g"] < materials.filament_grams(prints, 1.24)
    assert m["cost"]["mold"] is None  # no prices given
    assert "Give --silicone-price" in ins
    assert doc["metrics"]["contact_angles"]["all"]["faces"] > 0


def test_design_json_rounds_the_masses_and_costs_not_the_densities():
    p = dict(params.defaults(), silicone_density=1.15, filament_density=1.27, silicone_price=33.3333)
    r = materials.rounded(materials.summary({1: 100.04, 2: 100.0}, 10.0, 123.456, p))
    assert r["silicone"]["density_g_ml"] == 1.15 and r["filament"]["density_g_cm3"] == 1.27
    assert r["silicone"]["pieces"][0]["ml"] == 100.0 and r["filament"]["g"] == 123.5
    assert r["silicone"]["pieces"][0]["mix_g"] == round(100.04 * 1.15 * 1.1, 1)
    assert r["cost"]["mold_silicone"] == round((100.04 + 100.0) * 1.15 * 1.1 / 1000 * 33.3333, 3)
    assert r["prices_per_kg"]["silicone"] == 33.3333
