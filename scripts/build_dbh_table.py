"""Regenerate src/greenscapes/plants/data/dbh_allometry.csv: per-species DBH from crown diameter.

    python scripts/build_dbh_table.py [--data ../shared/data/allometry/usda-urban-tree-database]

For every tree species of the library (``build_species_table.TREES``), an ordinary least-squares
fit over all its measured trees in the USDA Urban Tree Database (McPherson, van Doorn & Peper 2016,
doi:10.2737/RDS-2016-0005, table TS3) with DBH and both crown diameters recorded:

    ln DBH = α + β·ln D,   D = (CdiaPar + CDiaPerp)/2 the mean crown diameter [m], DBH [cm],

back-transformed with Baskerville's (1972) log-bias correction, DBH = exp(α + s²/2)·D^β, s² the
residual variance of the fit (n − 2 degrees of freedom). The table stores k = exp(α + s²/2) [cm]
and β, with the fit's n, r² and range of D (outside it the estimate is an extrapolation). Shrubs are
not in TS3 and get no row. The TS6 equations run the other way (DBH → crown diameter, per climate
region, of several forms); a direct fit of DBH on crown diameter is the regression that predicts
DBH from what the layout knows, and is one equation form for every species.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from build_species_table import DEFAULT_DATA, REPO, TREES, USDA_SOURCE, _num, read_ts3

TARGET = REPO / "src" / "greenscapes" / "plants" / "data" / "dbh_allometry.csv"
COLUMNS = ("name", "dbh_coef_cm", "dbh_exponent", "n_trees", "r2", "cdia_min_m", "cdia_max_m")
HEADER = (
    "# DBH [cm] = dbh_coef_cm * D**dbh_exponent, D the mean crown diameter [m]: per-species OLS fit of\n"
    "# ln DBH on ln D over the trees of the USDA Urban Tree Database TS3 (McPherson et al. 2016,\n"
    "# doi:10.2737/RDS-2016-0005), dbh_coef_cm = exp(alpha + s^2/2) (Baskerville 1972 log-bias\n"
    "# correction); n_trees, r2 and the fitted range of D [m] for reference.\n"
    "# Built by scripts/build_dbh_table.py.\n"
)


def fit(dbh_cm: np.ndarray, cdia_m: np.ndarray) -> tuple[float, float, float]:
    """(k [cm], β, r²) of DBH = k·D^β: the least-squares line of ln DBH on ln D, k = exp(α + s²/2)."""
    x, y = np.log(cdia_m), np.log(dbh_cm)
    beta, alpha = np.polyfit(x, y, 1)
    residual = y - (alpha + beta * x)
    s2 = float(residual @ residual) / (len(x) - 2)
    r2 = 1.0 - float(residual @ residual) / float(((y - y.mean()) ** 2).sum())
    return float(np.exp(alpha + 0.5 * s2)), float(beta), r2


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args()
    rows = read_ts3(args.data)
    with TARGET.open("w", newline="", encoding="utf-8") as fh:
        fh.write(HEADER)
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(COLUMNS)
        for spec in TREES:
            m = np.array(
                [
                    [_num(r, "DBH (cm)"), _num(r, "CdiaPar (m)"), _num(r, "CDiaPerp (m)")]
                    for r in rows
                    if r["ScientificName"] == spec.usda_name
                ]
            )
            m = m[np.isfinite(m).all(axis=1)]
            cdia = m[:, 1:].mean(axis=1)
            k, beta, r2 = fit(m[:, 0], cdia)
            writer.writerow(
                [spec.name, f"{k:.5g}", f"{beta:.5g}", len(m), f"{r2:.3f}", f"{cdia.min():.3g}",
                 f"{cdia.max():.3g}"]
            )  # fmt: skip
    print(f"wrote {TARGET} ({len(TREES)} species; {USDA_SOURCE})")


if __name__ == "__main__":
    main()
