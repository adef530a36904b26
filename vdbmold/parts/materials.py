"""What a maker buys: grams of part A and part B of the silicone per piece and of the resin per
cast (with the mixing allowance), the filament of the printed parts, and what they cost.

Pure arithmetic on volumes, densities, mix ratios and prices; design.json's `materials` (written
by the pipeline) and the report (which recomputes it for a folder written before it existed) both
come from `summary`. Prices are per kg in the user's currency: no currency symbol is assumed, and
a cost is None where its price is not set.

The filament's mass is the printed parts' volume times the filament's density: an upper bound,
since a slicer prints the inside with infill. `summary` takes the grams, so that a slicer's own
estimate can replace it (with its source).
"""

from __future__ import annotations

from vdbmold import config
from vdbmold import params as params_mod

#: The printed parts whose filament the mold takes: the shells, the (block) metamolds and the
#: channel pins; a metamold's plate form is an alternative to its block and uses less.
MOLD_PRINTS = ("shell_", "metamold_", "pin_")

FILAMENT_UPPER_BOUND = "the printed parts' volume x the filament's density: an upper bound, a slicer's infill uses less"


def mix(ml: float | None, density: float, ratio: list[float], allowance: float = config.MIX_ALLOWANCE) -> dict:
    """One pour of a two-part material: its volume `ml` (ml) and mass at `density` (g/ml), the
    amount to mix with the `allowance` (a share: 0.1 is 10 % for what stays in the cup) and the
    grams of part A and part B in that mix at `ratio` [A, B] by weight. Values None when `ml` is."""
    a, b = float(ratio[0]), float(ratio[1])
    if ml is None:
        return {"ml": None, "g": None, "mix_ml": None, "mix_g": None, "part_a_g": None, "part_b_g": None}
    g = ml * density
    mix_g = g * (1 + allowance)
    return {
        "ml": ml,
        "g": g,
        "mix_ml": ml * (1 + allowance),
        "mix_g": mix_g,
        "part_a_g": mix_g * a / (a + b),
        "part_b_g": mix_g * b / (a + b),
    }


def filament_grams(print_volumes_cm3: dict, density_g_cm3: float, plates: bool = False) -> float | None:
    """The filament of the mold's printed parts (MOLD_PRINTS; {part: print volume cm^3}) as solid
    plastic at `density_g_cm3`: an upper bound (FILAMENT_UPPER_BOUND). With the block metamolds,
    or with `plates` each metamold's plate form where there is one. None without parts."""
    vols = {n: float(v) for n, v in print_volumes_cm3.items() if n.startswith(MOLD_PRINTS) and v is not None}
    if plates:
        vols.update({n[: -len("_plate")]: v for n, v in vols.items() if n.endswith("_plate")})
    vols = [v for n, v in vols.items() if not n.endswith("_plate")]
    return sum(vols) * density_g_cm3 if vols else None


def cost(grams: float | None, price_per_kg: float | None) -> float | None:
    """What `grams` cost at `price_per_kg`; None when either is unknown."""
    if grams is None or price_per_kg is None:
        return None
    return grams / 1000.0 * price_per_kg


def _total(*xs: float | None) -> float | None:
    """The sum, None when any term is None."""
    return None if any(x is None for x in xs) else sum(xs)


def summary(
    silicone_ml: dict,
    resin_ml: float | None,
    filament_g: float | None,
    params: dict,
    filament_source: str = FILAMENT_UPPER_BOUND,
    filament_plates_g: float | None = None,
) -> dict:
    """design.json's `materials`: per silicone piece ({1: ml, 2: ml} in, a list of `mix` with its
    `piece` out) and for the resin of one cast the pour (`mix`), the filament, the prices and the costs: the mold's (the silicone of both
    pieces as mixed, and the filament) and each cast's (the resin as mixed). `params` gives the
    densities, the mix ratios and the prices (missing ones: the table's defaults). The filament's
    cost is of `filament_g` (the block metamolds); `filament_plates_g`, with the plates, is stated
    beside it. Exact values (`rounded` rounds them for design.json)."""
    p = params_mod.defaults()
    p.update({k: v for k, v in params.items() if k in p and (v is not None or k.endswith("_price"))})
    ratio, resin_ratio = [float(x) for x in p["mix_ratio"]], [float(x) for x in p["resin_mix_ratio"]]
    dens = p["silicone_density"]
    pieces = [dict(piece=k, **mix(silicone_ml.get(k), dens, ratio)) for k in (1, 2)]
    silicone_g = _total(*(x["mix_g"] for x in pieces))
    resin = mix(resin_ml, p["resin_density"], resin_ratio)
    prices = {k: p[f"{k}_price"] for k in ("silicone", "resin", "filament")}
    mold_silicone = cost(silicone_g, prices["silicone"])
    mold_filament = cost(filament_g, prices["filament"])
    return {
        "allowance": config.MIX_ALLOWANCE,
        "silicone": {
            "mix_ratio": ratio,
            "density_g_ml": dens,
            "pieces": pieces,
            "mix_g": silicone_g,
            "part_a_g": _total(*(x["part_a_g"] for x in pieces)),
            "part_b_g": _total(*(x["part_b_g"] for x in pieces)),
        },
        "resin": dict(resin, mix_ratio=resin_ratio, density_g_ml=p["resin_density"]),
        "filament": {
            "g": filament_g,
            "g_with_plates": filament_plates_g,
            "cost_with_plates": cost(filament_plates_g, prices["filament"]),
            "density_g_cm3": p["filament_density"],
            "upper_bound": filament_source == FILAMENT_UPPER_BOUND,
            "source": filament_source if filament_g is not None else "parts not built",
        },
        "prices_per_kg": prices,
        "cost": {
            "mold_silicone": mold_silicone,
            "mold_filament": mold_filament,
            "mold": _total(mold_silicone, mold_filament),
            "cast_resin": cost(resin["mix_g"], prices["resin"]),
        },
    }


#: Where the filament grams come from when the parts were sliced or estimated (design.json `printing`).
PRINTING_SLICED = "the slicer's filament for what is printed (the faster metamold form), design.json printing.total"
PRINTING_ESTIMATE = "estimated from the parts' perimeters and infill (not sliced), design.json printing.total"


def printing_source(total: dict) -> str:
    """The filament's source of design.json's `printing.total`: sliced, or the estimate."""
    return PRINTING_ESTIMATE if total["estimate"] else PRINTING_SLICED


def with_filament(doc: dict, total: dict, params: dict) -> dict:
    """design.json's `materials` `doc` again with the filament of `printing.total` (`vdbmold slice`
    replaces the estimate with the slicer's grams), rounded as design.json keeps it."""
    ml = {pc["piece"]: pc["ml"] for pc in doc["silicone"]["pieces"]}
    return rounded(summary(ml, doc["resin"]["ml"], total["filament_g"], params, printing_source(total)))


#: The keys of `summary` that are masses (g) or volumes (ml), rounded to 0.1 in design.json.
MASSES = ("ml", "g", "mix_ml", "mix_g", "part_a_g", "part_b_g", "g_with_plates")


def rounded(x: object, key: str = "") -> object:
    """A `summary` as design.json keeps it: masses and volumes to 0.1 (g, ml), costs to 0.001."""
    if isinstance(x, dict):
        return {k: rounded(v, k) for k, v in x.items()}
    if isinstance(x, list):
        return [rounded(v, key) for v in x]
    if not isinstance(x, float):
        return x
    if key in MASSES:
        return round(x, 1)
    if key.startswith(("mold", "cast", "cost")):
        return round(x, 3)
    return x
