"""What to buy for a mold and for each cast (INSTRUCTIONS.md's list and the pour steps' weighing
lines): grams of part A and part B of the silicone and the resin at their mix ratios, the
filament, and the costs where prices are given (design.json `materials`, parts/materials.py)."""

from __future__ import annotations

from vdbmold import config
from vdbmold.params import ratio_text


def weigh_line(what: str, m: dict, ratio: list, option: str) -> str:
    """'Weigh 412 g of part A and 412 g of part B (mix ratio 1:1 by weight, ...)' for one pour
    `m` (materials.mix) of `what` (silicone, resin) mixed at `ratio`; `option` sets the ratio."""
    r = ratio_text(ratio)
    default = (
        f"vdbmold's default: use the ratio on your {what}'s datasheet, {option} A:B"
        if [float(x) for x in ratio] == [1.0, 1.0]
        else f"as set with {option}"
    )
    if m.get("part_a_g") is None:
        return f"Mix parts A and B of the {what} at {r} by weight ({default})."
    return (
        f"Weigh {m['part_a_g']:.0f} g of part A and {m['part_b_g']:.0f} g of part B "
        f"({m['mix_g']:.0f} g together, the {config.MIX_ALLOWANCE * 100:.0f} % allowance included; mix ratio {r} by "
        f"weight, {default})."
    )


def money(x: float | None) -> str:
    """A cost in the prices' currency (no symbol assumed): '12.34'."""
    return f"{x:.2f}" if x is not None else "n/a"


def shopping(fx: dict) -> list[str]:
    """What to buy for the mold and for each cast, in grams, and what it costs where the prices
    are given (--silicone-price, --resin-price, --filament-price, per kg)."""
    m = fx["materials"]
    sil, res, fil = m["silicone"], m["resin"], m["filament"]
    c, pr = m["cost"], m["prices_per_kg"]
    lines = []
    if sil.get("mix_g") is not None:
        lines.append(
            f"Silicone for the mold (both pieces, {m['allowance'] * 100:.0f} % allowance included): {sil['mix_g']:.0f} g, "
            f"{sil['part_a_g']:.0f} g of part A and {sil['part_b_g']:.0f} g of part B at {ratio_text(sil['mix_ratio'])} "
            f"by weight"
            + (f"; cost {money(c['mold_silicone'])} at {pr['silicone']:g} per kg" if pr["silicone"] is not None else "")
            + "."
        )
    if res.get("mix_g") is not None:
        lines.append(
            f"Resin per cast ({m['allowance'] * 100:.0f} % allowance included): {res['mix_g']:.0f} g, {res['part_a_g']:.0f} g "
            f"of part A and {res['part_b_g']:.0f} g of part B at {ratio_text(res['mix_ratio'])} by weight"
            + (f"; cost {money(c['cast_resin'])} per cast at {pr['resin']:g} per kg" if pr["resin"] is not None else "")
            + "."
        )
    if fil.get("g") is not None:
        lines.append(
            f"Filament for the printed parts (shells, pins and the metamolds): {'at most ' if fil.get('upper_bound') else ''}"
            f"{fil['g']:.0f} g"
            + (
                f", {fil['g_with_plates']:.0f} g with the metamolds' plates instead of the blocks"
                if fil.get("g_with_plates")
                else ""
            )
            + f" ({fil['source']})"
            + (
                f"; cost {'at most ' if fil.get('upper_bound') else ''}{money(c['mold_filament'])} at {pr['filament']:g} per kg"
                if pr["filament"] is not None
                else ""
            )
            + "."
        )
    if c.get("mold") is not None:
        lines.append(f"The mold costs {money(c['mold'])} (silicone and filament, in the currency of the prices).")
    if not any(v is not None for v in pr.values()):
        lines.append("Give --silicone-price, --resin-price and --filament-price (per kg) for the costs.")
    return lines
