import numpy as np
import pytest

from vdbmold.errors import InputError
from vdbmold.params import validate
from vdbmold.state import Design


def test_stages_add_but_never_replace_or_edit():
    d = Design({})
    a = np.zeros(3)
    d.add(field=a)
    with pytest.raises(AttributeError, match="never replace"):
        d.add(field=np.ones(3))
    with pytest.raises(ValueError):
        d.field[0] = 1.0  # frozen when added
    with pytest.raises(AttributeError):
        d.other = 3
    with pytest.raises(AttributeError, match="which stage"):
        _ = d.missing
    with d.timed("x"):
        pass
    assert "x" in d.timings


@pytest.mark.parametrize(
    "bad",
    [
        {"silicone_thickness": -1},
        {"silicone_thickness": 0},
        {"epsilon": 0},
        {"seam_zone": 0.5},
        {"seam_zone": -0.1},
        {"directions": 1},
        {"resolution": 2.5},
        {"voxel_size": -1},
        {"tilt_deg": 90},
        {"max_hole": 0},
        {"silicone_thickness": "thick"},
        {"nonsense": 1},
        {"epsilon": float("nan")},
    ],
)
def test_parameters_out_of_range_are_refused(bad):
    with pytest.raises(InputError):
        validate(bad)


def test_defaults_are_filled_in():
    p = validate({"voxel_size": 2})
    assert p["voxel_size"] == 2.0 and p["silicone_thickness"] == 15.0 and p["epsilon"] == 0.25
