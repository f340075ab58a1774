"""Regenerate src/greenscapes/plants/data/species.csv from the USDA Urban Tree Database.

    python scripts/build_species_table.py [--data ../shared/data/allometry/usda-urban-tree-database]

Trees: McPherson, van Doorn & Peper (2016), Urban Tree Database, USDA Forest Service Research Data
Archive, doi:10.2737/RDS-2016-0005 (update of 2020-01-21), table TS3 (14,487 measured trees).
Per species, the *mature* trees are those whose DBH lies between the species' 60th and 95th DBH
percentiles (the larger size classes, without the extreme outliers). From them, with medians as
the centre and 1.4826·MAD as the spread (floored at 5 % of the centre):

- a, b = CdiaPar / 2, CDiaPerp / 2 (crown radii along and across the street) [m];
- c = TreeHt, total height [m]; crown-base ratio = CrnBase / TreeHt;
- crown shape = the most frequent TS3 shape code (1 cylinder, 2 ellipsoid, 3 paraboloid,
  4 inverted paraboloid) of the species' trees;
- LAD = leaf area / crown-envelope volume of that shape [m²/m³];
- k_shade = 1 − exp(−G·LAD·h) with G = 0.5 (spherical leaf angles) and h = 1 m, the shade voxel;
- k_bio = Jenkins et al. (2003) above-ground dry biomass exp(β0 + β1·ln DBH) divided by the
  canopy volume (4/3)·π·a·b·(CrnHt/2) [kg/m³], per tree;
- leaf-on transmissivity = mean over the crown footprint of exp(−G·LAD·ℓ), ℓ the vertical chord;
- class = large_tree when the mature median height is ≥ 14 m, else small_tree;
- prior weight π = the species' share of measured trees within its class (a planting-frequency
  proxy from the 17 US reference cities).

Shrubs are not in TS3: heights and spreads come from published horticultural ranges (source per
row), centre = mid-range, spread = range / 4; LAD is the median of the database's juvenile
(DBH < 10 cm) small broadleaf trees, deciduous (BDS) or evergreen (BES), shrub-sized woody
plants with the closest leaf display; k_bio the median of the same juvenile trees.

k_ac, for every species, is the acoustic interaction fraction of its mesh (the mean fraction of
rays that meet foliage, from the Monte-Carlo descriptors) over three mesh seeds; s_rand and d_n are
the means of the same descriptors over the same seeds, and (mu_x, mu_y, mu_z) is the mean of the
three resultant directions μ, renormalised to unit length ((0, 0, 0) if the mean vanishes).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from greenscapes.plants.acoustic_descriptors import cached_descriptors
from greenscapes.plants.meshes import TreeForm, crown_radius_factor, crown_volume_m3, tree_mesh

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data" / "allometry" / "usda-urban-tree-database"
TARGET = REPO / "src" / "greenscapes" / "plants" / "data" / "species.csv"
USDA_SOURCE = "USDA Urban Tree Database TS3 (McPherson et al. 2016, doi:10.2737/RDS-2016-0005)"

G_LEAF = 0.5  # leaf projection function for spherically distributed leaf angles
SHADE_VOXEL_M = 1.0  # voxel size of the shade model (issue 7 default)
LARGE_TREE_MIN_HEIGHT_M = 14.0
MATURE_DBH_PERCENTILES = (60.0, 95.0)
MIN_RELATIVE_STD = 0.05
MESH_SEEDS = (0, 1, 2)
SHAPES = {1: "cylinder", 2: "ellipsoid", 3: "paraboloid", 4: "inverted_paraboloid"}

#: Jenkins et al. (2003) species groups, (β0, β1), biomass [kg] from DBH [cm].
JENKINS = {
    "aspen/alder/cottonwood/willow": (-2.2094, 2.3867),
    "soft maple/birch": (-1.9123, 2.3651),
    "mixed hardwood": (-2.4800, 2.4835),
    "hard maple/oak/hickory/beech": (-2.0127, 2.4342),
    "cedar/larch": (-2.0336, 2.2592),
    "douglas-fir": (-2.2304, 2.4435),
    "true fir/hemlock": (-2.5384, 2.4814),
    "pine": (-2.5356, 2.4349),
    "spruce": (-2.0773, 2.3323),
    "woodland juniper/oak/mesquite": (-0.7152, 1.7029),
}


@dataclass(frozen=True)
class TreeSpec:
    """A tree species taken from TS3: its TS3 name, the name we show, its Jenkins group."""

    usda_name: str
    name: str
    common_name: str
    jenkins_group: str
    evergreen: bool
    foliage_hex: str


# Jenkins groups: maples by wood density (Norway and sugar maple with the hard maples, red and
# silver maple, Japanese maple and birch with the soft maples); oaks and hornbeam with the hard
# hardwoods; the other broadleaves as mixed hardwood; conifers by genus.
TREES = (
    TreeSpec(
        "Acer platanoides",
        "Acer platanoides",
        "Norway maple",
        "hard maple/oak/hickory/beech",
        False,
        "#3e7d32",
    ),
    TreeSpec("Acer saccharinum", "Acer saccharinum", "silver maple", "soft maple/birch", False, "#6a9a4a"),
    TreeSpec("Acer rubrum", "Acer rubrum", "red maple", "soft maple/birch", False, "#5a8a3a"),
    TreeSpec(
        "Acer saccharum", "Acer saccharum", "sugar maple", "hard maple/oak/hickory/beech", False, "#4a8030"
    ),
    TreeSpec("Tilia cordata", "Tilia cordata", "small-leaved lime", "mixed hardwood", False, "#4f8f3a"),
    TreeSpec("Tilia americana", "Tilia americana", "American basswood", "mixed hardwood", False, "#55923c"),
    TreeSpec(
        "Platanus x acerifolia", "Platanus × acerifolia", "London plane", "mixed hardwood", False, "#5c8c3c"
    ),
    TreeSpec(
        "Quercus rubra", "Quercus rubra", "northern red oak", "hard maple/oak/hickory/beech", False, "#3f6f2a"
    ),
    TreeSpec(
        "Quercus palustris", "Quercus palustris", "pin oak", "hard maple/oak/hickory/beech", False, "#44742c"
    ),
    TreeSpec(
        "Gleditsia triacanthos", "Gleditsia triacanthos", "honey locust", "mixed hardwood", False, "#8aac4a"
    ),
    TreeSpec(
        "Fraxinus pennsylvanica", "Fraxinus pennsylvanica", "green ash", "mixed hardwood", False, "#5a8e40"
    ),
    TreeSpec("Ulmus americana", "Ulmus americana", "American elm", "mixed hardwood", False, "#4d8536"),
    TreeSpec("Celtis occidentalis", "Celtis occidentalis", "hackberry", "mixed hardwood", False, "#5f8f45"),
    TreeSpec(
        "Liquidambar styraciflua", "Liquidambar styraciflua", "sweetgum", "mixed hardwood", False, "#4b7f34"
    ),
    TreeSpec("Ginkgo biloba", "Ginkgo biloba", "ginkgo", "mixed hardwood", False, "#7fa64a"),
    TreeSpec("Zelkova serrata", "Zelkova serrata", "Japanese zelkova", "mixed hardwood", False, "#5a9042"),
    TreeSpec(
        "Aesculus hippocastanum",
        "Aesculus hippocastanum",
        "horse chestnut",
        "mixed hardwood",
        False,
        "#3d7a30",
    ),
    TreeSpec("Betula pendula", "Betula pendula", "silver birch", "soft maple/birch", False, "#7aa84e"),
    TreeSpec("Pinus strobus", "Pinus strobus", "eastern white pine", "pine", True, "#2f5f3a"),
    TreeSpec("Picea pungens", "Picea pungens", "blue spruce", "spruce", True, "#4f7a74"),
    TreeSpec("Prunus cerasifera", "Prunus cerasifera", "cherry plum", "mixed hardwood", False, "#7a4a5a"),
    TreeSpec("Prunus serrulata", "Prunus serrulata", "Japanese cherry", "mixed hardwood", False, "#6a8a45"),
    TreeSpec("Malus sp.", "Malus", "crab apple", "mixed hardwood", False, "#64923f"),
    TreeSpec(
        "Crataegus x lavallei", "Crataegus × lavallei", "Lavalle hawthorn", "mixed hardwood", False, "#4e8034"
    ),
    TreeSpec("Cornus florida", "Cornus florida", "flowering dogwood", "mixed hardwood", False, "#5e8c44"),
    TreeSpec("Pyrus calleryana", "Pyrus calleryana", "Callery pear", "mixed hardwood", False, "#588a3e"),
    TreeSpec("Cercis canadensis", "Cercis canadensis", "eastern redbud", "mixed hardwood", False, "#6b9648"),
    TreeSpec(
        "Koelreuteria paniculata",
        "Koelreuteria paniculata",
        "golden rain tree",
        "mixed hardwood",
        False,
        "#7c9e46",
    ),
    TreeSpec(
        "Lagerstroemia indica", "Lagerstroemia indica", "crape myrtle", "mixed hardwood", False, "#6a9a52"
    ),
    TreeSpec(
        "Carpinus betulus 'Fastigiata'",
        "Carpinus betulus 'Fastigiata'",
        "upright hornbeam",
        "hard maple/oak/hickory/beech",
        False,
        "#4c8a3a",
    ),
    TreeSpec("Acer palmatum", "Acer palmatum", "Japanese maple", "soft maple/birch", False, "#8a3a30"),
    TreeSpec(
        "Magnolia grandiflora", "Magnolia grandiflora", "southern magnolia", "mixed hardwood", True, "#2f6a35"
    ),
)


@dataclass(frozen=True)
class ShrubSpec:
    """A shrub from horticultural size ranges [m]."""

    name: str
    common_name: str
    height_m: tuple[float, float]
    spread_m: tuple[float, float]
    crown_shape: str
    evergreen: bool
    foliage_hex: str
    source: str


SHRUBS = (
    ShrubSpec(
        "Buxus sempervirens",
        "common box",
        (0.5, 1.5),
        (0.5, 1.5),
        "ellipsoid",
        True,
        "#2e5e2a",
        "clipped hedge / topiary height 0.5–1.5 m, woodgrow.com/shop/box-2 (spread taken equal to height)",
    ),
    ShrubSpec(
        "Cornus sanguinea",
        "common dogwood",
        (1.5, 2.5),
        (1.5, 2.5),
        "inverted_paraboloid",
        False,
        "#5a8a3c",
        "RHS plant profile 4408: ultimate height 1.5–2.5 m, spread 1.5–2.5 m",
    ),
    ShrubSpec(
        "Viburnum opulus",
        "guelder rose",
        (2.0, 3.0),
        (1.2, 1.8),
        "ellipsoid",
        False,
        "#4f8a3a",
        "boscoalbergati.it/snowball-viburnum-opulus: up to 3 m high, about 1.5 m across",
    ),
    ShrubSpec(
        "Ligustrum vulgare",
        "wild privet",
        (3.0, 5.0),
        (4.0, 5.0),
        "ellipsoid",
        False,
        "#3f7532",
        "bowhayestrees.co.uk common privet: final height 3–5 m, spread 4–5 m",
    ),
    ShrubSpec(
        "Syringa vulgaris",
        "common lilac",
        (3.0, 5.0),
        (2.0, 4.0),
        "inverted_paraboloid",
        False,
        "#5c8a48",
        "heritagefruittrees.com.au lilacs: garden cultivars 3–5 m; vdberk.com: about as wide as high",
    ),
    ShrubSpec(
        "Rosa rugosa",
        "rugosa rose",
        (1.3, 2.0),
        (1.5, 2.0),
        "ellipsoid",
        False,
        "#4a7d38",
        "KPU plant database (plantdatabase.kpu.ca/PlantPrint/roru): 1.3–2.0 m × 1.5–2.0 m",
    ),
)


def read_ts3(data_dir: Path) -> list[dict[str, str]]:
    with gzip.open(data_dir / "TS3_Raw_tree_data.csv.gz", "rt", encoding="latin-1") as fh:
        return [{k: v.strip() for k, v in row.items()} for row in csv.DictReader(fh)]


def _num(row: dict[str, str], key: str) -> float:
    value = float(row[key]) if row[key] else -1.0
    return value if value > 0 else math.nan


def robust(values: np.ndarray) -> tuple[float, float]:
    """(median, 1.4826·MAD floored at MIN_RELATIVE_STD·|median|) of the finite values."""
    v = values[np.isfinite(values)]
    centre = float(np.median(v))
    spread = 1.4826 * float(np.median(np.abs(v - centre)))
    return centre, max(spread, MIN_RELATIVE_STD * abs(centre))


def vertical_transmissivity(shape: str, lad: float, crown_height_m: float, samples: int = 2001) -> float:
    """Mean over the crown footprint of exp(−G·LAD·ℓ(ρ)); ℓ(ρ) = h_c·|{t : r(t) ≥ ρ}|.

    The footprint of a solid of revolution with radius profile r(t) is a disc; a point at
    relative radius ρ has a vertical chord through the crown of length h_c times the measure of the
    relative heights t where r(t) ≥ ρ. Area weighting: ∫ 2ρ·exp(−G·LAD·ℓ(ρ)) dρ over [0, 1].
    """
    t = np.linspace(0.0, 1.0, samples)
    r = crown_radius_factor(shape, t)
    rho = np.linspace(0.0, 1.0, samples)
    chord = crown_height_m * (r[None, :] >= rho[:, None]).mean(axis=1)
    return float(np.trapezoid(2.0 * rho * np.exp(-G_LEAF * lad * chord), rho))


def k_shade(lad: np.ndarray | float) -> np.ndarray | float:
    """Shadow strength of one voxel: 1 − exp(−G·LAD·h)."""
    return 1.0 - np.exp(-G_LEAF * np.asarray(lad) * SHADE_VOXEL_M)


def jenkins_kg(group: str, dbh_cm: np.ndarray) -> np.ndarray:
    b0, b1 = JENKINS[group]
    return np.exp(b0 + b1 * np.log(dbh_cm))


def tree_rows(rows: list[dict[str, str]]) -> list[dict[str, object]]:
    out = []
    counts = Counter(r["ScientificName"] for r in rows)
    for spec in TREES:
        trees = [r for r in rows if r["ScientificName"] == spec.usda_name]
        cols = ["DBH (cm)", "TreeHt (m)", "CrnBase", "CrnHt (m)", "CdiaPar (m)", "CDiaPerp (m)", "Leaf (m2)"]
        m = np.array([[_num(r, k) for k in cols] for r in trees])
        dbh = m[:, 0]
        lo, hi = np.nanpercentile(dbh, MATURE_DBH_PERCENTILES)
        mature = (dbh >= lo) & (dbh <= hi) & np.all(np.isfinite(m[:, [0, 1, 3, 4, 5]]), axis=1)
        mt = m[mature]
        shape_codes = Counter(int(r["Shape"]) for r in trees if r["Shape"].lstrip("-").isdigit())
        shape = SHAPES[max((c for c in shape_codes if c in SHAPES), key=lambda c: shape_codes[c])]
        a, b = mt[:, 4] / 2.0, mt[:, 5] / 2.0
        height, crown_h = mt[:, 1], mt[:, 3]
        base_ratio = np.clip(1.0 - crown_h / height, 0.0, 0.9)
        volume = np.array(
            [
                crown_volume_m3(TreeForm(shape, ai, bi, hi_, 1.0 - ci / hi_, 1.0, 0.0))
                for ai, bi, hi_, ci in zip(a, b, height, np.minimum(crown_h, height), strict=True)
            ]
        )
        lad = mt[:, 6] / volume
        biomass = jenkins_kg(spec.jenkins_group, mt[:, 0]) / ((4.0 / 3.0) * np.pi * a * b * crown_h / 2.0)
        row = _common_row(spec.name, spec.common_name, shape, a, b, height, base_ratio, lad, biomass)
        row.update(
            cls="large_tree" if row["c_m"] >= LARGE_TREE_MIN_HEIGHT_M else "small_tree",
            trunk_diameter_m=round(float(np.median(mt[:, 0])) / 100.0, 3),
            jenkins_group=spec.jenkins_group,
            evergreen=spec.evergreen,
            foliage_hex=spec.foliage_hex,
            n_trees=int(mature.sum()),
            weight_count=counts[spec.usda_name],
            source=USDA_SOURCE,
        )
        out.append(row)
    return out


def _common_row(name, common, shape, a, b, height, base_ratio, lad, biomass) -> dict[str, object]:
    (am, asd), (bm, bsd), (cm, csd) = robust(a), robust(b), robust(height)
    ladm, ladsd = robust(lad)
    ksm, kssd = robust(np.asarray(k_shade(lad)))
    kbm, kbsd = robust(biomass)
    base = float(np.median(base_ratio))
    return {
        "name": name,
        "common_name": common,
        "crown_shape": shape,
        "a_m": am,
        "a_std_m": asd,
        "b_m": bm,
        "b_std_m": bsd,
        "c_m": cm,
        "c_std_m": csd,
        "crown_base_ratio": base,
        "lad_m2_m3": ladm,
        "lad_std_m2_m3": ladsd,
        "transmissivity": vertical_transmissivity(shape, ladm, cm * (1.0 - base)),
        "k_shade": ksm,
        "k_shade_std": kssd,
        "k_bio_kg_m3": kbm,
        "k_bio_std_kg_m3": kbsd,
    }


def shrub_rows(rows: list[dict[str, str]]) -> list[dict[str, object]]:
    out = []
    juvenile: dict[bool, tuple[np.ndarray, np.ndarray]] = {}
    for evergreen, tree_type in ((False, "BDS"), (True, "BES")):
        lad, bio = [], []
        for r in rows:
            vals = [_num(r, k) for k in ("DBH (cm)", "CrnHt (m)", "CdiaPar (m)", "CDiaPerp (m)", "Leaf (m2)")]
            if r["TreeType"] != tree_type or not all(np.isfinite(vals)) or vals[0] >= 10.0:
                continue
            dbh, ch, d1, d2, leaf = vals
            lad.append(leaf / ((2.0 / 3.0) * np.pi * (d1 / 2) * (d2 / 2) * ch))
            bio.append(
                float(jenkins_kg("mixed hardwood", np.array(dbh)))
                / ((4 / 3) * np.pi * (d1 / 2) * (d2 / 2) * ch / 2)
            )
        juvenile[evergreen] = (np.array(lad), np.array(bio))
    for s in SHRUBS:
        lad, bio = juvenile[s.evergreen]
        juvenile_type = "BES" if s.evergreen else "BDS"
        row = _common_row(
            s.name,
            s.common_name,
            s.crown_shape,
            np.array([0.0]),
            np.array([0.0]),
            np.array([0.0]),
            np.array([0.05]),
            lad,
            bio,
        )
        for key, (lo, hi), half in (
            ("a", s.spread_m, True),
            ("b", s.spread_m, True),
            ("c", s.height_m, False),
        ):
            f = 0.5 if half else 1.0
            row[f"{key}_m"] = f * (lo + hi) / 2.0
            row[f"{key}_std_m"] = max(f * (hi - lo) / 4.0, MIN_RELATIVE_STD * row[f"{key}_m"])
        row["transmissivity"] = vertical_transmissivity(s.crown_shape, row["lad_m2_m3"], row["c_m"] * 0.95)
        row.update(
            cls="shrub",
            trunk_diameter_m=0.0,
            jenkins_group="mixed hardwood (juvenile BDS/BES median)",
            evergreen=s.evergreen,
            foliage_hex=s.foliage_hex,
            n_trees=len(lad),
            weight_count=1,
            source=f"{s.source}; LAD and k_bio: {USDA_SOURCE}, juvenile {juvenile_type} trees",
        )
        out.append(row)
    return out


def add_acoustics(row: dict[str, object]) -> None:
    """k_ac = mean interaction fraction of the species' mesh over MESH_SEEDS (robust spread); s_rand,
    d_n = means over the seeds; μ = the mean of the seeds' μ, renormalised."""
    form = TreeForm(
        str(row["crown_shape"]),
        float(row["a_m"]),
        float(row["b_m"]),
        float(row["c_m"]),  # type: ignore[arg-type]
        float(row["crown_base_ratio"]),
        float(row["lad_m2_m3"]),
        float(row["trunk_diameter_m"]),  # type: ignore[arg-type]
    )
    desc = [cached_descriptors(tree_mesh(form, seed)) for seed in MESH_SEEDS]
    hits = np.array([d.hit_fraction for d in desc])
    row["k_ac"] = float(hits.mean())
    row["k_ac_std"] = max(float(hits.std(ddof=1)), MIN_RELATIVE_STD * float(hits.mean()))
    row["s_rand"] = float(np.mean([d.s_rand for d in desc]))
    row["d_n"] = float(np.mean([d.d_n for d in desc]))
    mu = np.mean([d.mu for d in desc], axis=0)
    norm = float(np.linalg.norm(mu))
    unit = mu / norm if norm > 0.0 else np.zeros(3)
    row["mu_x"], row["mu_y"], row["mu_z"] = (float(v) for v in unit)


COLUMNS = [
    "name",
    "common_name",
    "cls",
    "crown_shape",
    "a_m",
    "a_std_m",
    "b_m",
    "b_std_m",
    "c_m",
    "c_std_m",
    "k_shade",
    "k_shade_std",
    "k_bio_kg_m3",
    "k_bio_std_kg_m3",
    "k_ac",
    "k_ac_std",
    "s_rand",
    "d_n",
    "mu_x",
    "mu_y",
    "mu_z",
    "crown_base_ratio",
    "trunk_diameter_m",
    "lad_m2_m3",
    "lad_std_m2_m3",
    "transmissivity",
    "jenkins_group",
    "evergreen",
    "foliage_hex",
    "prior_weight",
    "n_trees",
    "source",
]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args()
    rows = read_ts3(args.data)
    table = tree_rows(rows) + shrub_rows(rows)
    for cls in ("large_tree", "small_tree", "shrub"):
        members = [r for r in table if r["cls"] == cls]
        total = sum(int(r["weight_count"]) for r in members)  # type: ignore[call-overload]
        for r in members:
            r["prior_weight"] = int(r["weight_count"]) / total  # type: ignore[call-overload]
    for r in table:
        add_acoustics(r)
    TARGET.parent.mkdir(parents=True, exist_ok=True)
    with TARGET.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(COLUMNS)
        for r in table:
            writer.writerow([f"{r[c]:.4g}" if isinstance(r[c], float) else r[c] for c in COLUMNS])
    counts = Counter(str(r["cls"]) for r in table)
    print(f"wrote {TARGET}: {dict(counts)}")


if __name__ == "__main__":
    main()
