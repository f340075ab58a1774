"""Experiment 5c: excess attenuation behind a vegetation belt against ISO 9613-2, and the
sensitivity of ΔL to the acoustic model's three uncalibrated constants.

The belt (a synthetic open site, no buildings, 2 m voxels): a dense two-layer planting of depth d
across the source–receiver line and 80 m long, Tilia cordata (the library's mean crown: a = 5.9 m,
c = 16.75 m) every 6 m over a Ligustrum vulgare understorey (a 4 m shrub, r = 2.25 m) every 3 m,
both on square lattices, so that the foliage is continuous from the ground to the canopy top (the
condition of ISO 9613-2's foliage term: dense foliage that blocks the view). Source 0.5 m above the
ground 10 m in front of the belt, three receivers 2 m high 5 m behind it, 10 m apart. ΔL is the
mean of the receivers' excess attenuation against the same grid without vegetation.

Reference: ISO 9613-2:1996, Annex A, Table A.1, attenuation A_fol of an octave band by propagation
through dense foliage over a curved path length d_f: 10 m ≤ d_f ≤ 20 m: 1 dB at 500 Hz and 1 kHz;
20 m ≤ d_f ≤ 200 m: 0.05 dB/m (500 Hz) and 0.06 dB/m (1 kHz) × d_f; no attenuation below 10 m. The
model's air is that of 1 kHz (``AcousticConfig.air_absorption_db_per_km``). With source and
receivers near the ground, d_f ≈ d.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from common import Units
from context import Context
from greenscapes.plants.species import crown_ellipsoid, load_library
from greenscapes.sim.acoustic_grid import AcousticConfig, Crowns, VoxelGrid
from greenscapes.sim.acoustics import DEFAULT_CONFIG, AcousticModel, mean_attenuation_db

NAME = "acoustic_belt"
TREE, SHRUB = "Tilia cordata", "Ligustrum vulgare"
TREE_SPACING_M, SHRUB_SPACING_M = 6.0, 3.0
#: Belt length across the line [m], source distance in front of it and receivers behind it [m].
LENGTH_M, FRONT_M, BEHIND_M = 80.0, 10.0, 5.0
#: Margin of open air around the source, the belt and the receivers [m]; domain width [m].
MARGIN_M, WIDTH_M = 20.0, 120.0
#: ISO 9613-2 Table A.1, dense foliage, (500 Hz, 1 kHz): dB for 10–20 m, dB/m for 20–200 m.
ISO_SHORT_DB = (1.0, 1.0)
ISO_PER_M_DB = (0.05, 0.06)
#: The uncalibrated constants and the factors applied to each.
CONSTANTS = ("scatter_loss", "diffusion_weight", "anisotropy")
FACTORS = (0.5, 2.0)


def iso_foliage_db(depth_m: float) -> tuple[float, float]:
    """A_fol [dB] at 500 Hz and 1 kHz for a foliage path of ``depth_m`` (ISO 9613-2 Table A.1; the
    table stops at 200 m)."""
    if depth_m < 10.0:
        return (0.0, 0.0)
    if depth_m <= 20.0:
        return ISO_SHORT_DB
    d = min(depth_m, 200.0)
    return (ISO_PER_M_DB[0] * d, ISO_PER_M_DB[1] * d)


def _lattice(x0: float, x1: float, y0: float, y1: float, step: float) -> np.ndarray:
    xs = np.arange(x0 + step / 2, x1, step)
    ys = np.arange(y0 + step / 2, y1, step)
    return np.array([(x, y) for x in xs for y in ys]).reshape(-1, 2)


def belt_crowns(x0_m: float, depth_m: float, y_mid_m: float) -> Crowns:
    """The two-layer belt from x0 to x0 + depth (module docstring), at the species' mean sizes."""
    lib = load_library()
    parts = []
    for name, step in ((TREE, TREE_SPACING_M), (SHRUB, SHRUB_SPACING_M)):
        j = lib.index(name)
        xy = _lattice(x0_m, x0_m + depth_m, y_mid_m - LENGTH_M / 2, y_mid_m + LENGTH_M / 2, step)
        a, b, c, *_ = lib.mu[j]
        cz, half = crown_ellipsoid(np.full(len(xy), c), np.full(len(xy), lib.crown_base_ratio[j]))
        centre = np.column_stack([xy, cz])
        axes = np.column_stack([np.full(len(xy), a), np.full(len(xy), b), half])
        parts.append((np.full(len(xy), j), centre, axes, np.full(len(xy), lib.mu[j, 5])))
    species, centre, axes, k_ac = (np.concatenate([p[k] for p in parts]) for k in range(4))
    return Crowns.of_species(lib, species, centre, axes, k_ac)


def belt_attenuation_db(depth_m: float, config: AcousticConfig = DEFAULT_CONFIG) -> dict[str, Any]:
    """ΔL [dB] of the receivers behind a belt of ``depth_m`` and their mean."""
    h = config.voxel_m
    x_belt = MARGIN_M + FRONT_M
    x_rec = x_belt + depth_m + BEHIND_M
    nx = math.ceil((x_rec + MARGIN_M) / h)
    ny = math.ceil(WIDTH_M / h)
    grid = VoxelGrid((0.0, 0.0), (math.ceil(config.height_m / h), ny, nx), h)
    y_mid = ny * h / 2
    source = np.array([MARGIN_M, y_mid, config.source_height_m])
    receivers = np.array([[x_rec, y_mid + dy, config.receiver_height_m] for dy in (-10.0, 0.0, 10.0)])
    model = AcousticModel.from_grid(grid, np.zeros(grid.size, bool), source, receivers, config)
    crowns = belt_crowns(x_belt, depth_m, y_mid)
    att = model.evaluate_crowns(crowns).attenuation_db
    return {
        "depth_m": depth_m,
        "plants": len(crowns),
        "receivers_db": att.tolist(),
        "mean_db": mean_attenuation_db(att),
    }


def settings(ctx: Context) -> dict[str, Any]:
    """Belt depths and the depth of the sensitivity table."""
    return {
        "depths_m": ctx.pick([10.0, 20.0], [10.0, 20.0, 30.0, 40.0, 60.0, 80.0]),
        "sensitivity_depth_m": 20.0,
    }


def run(ctx: Context) -> dict[str, Any]:
    """ΔL per depth beside ISO 9613-2, and the sensitivity table."""
    conf = settings(ctx)
    units = Units(ctx.out, NAME, {"settings": conf, "quick": ctx.quick})
    depths: list[dict[str, Any]] = [
        units.get(f"depth_{d:g}", belt_attenuation_db, d) | {"iso_db": iso_foliage_db(d)}
        for d in conf["depths_m"]
    ]
    base = units.get("sensitivity_default", belt_attenuation_db, conf["sensitivity_depth_m"])
    sensitivity = []
    for name in CONSTANTS:
        default = getattr(DEFAULT_CONFIG, name)
        for factor in FACTORS:
            value = min(default * factor, 1.0)
            override: dict[str, Any] = {name: value}
            config = dataclasses.replace(DEFAULT_CONFIG, **override)
            r = units.get(
                f"{name}_{factor:g}",
                belt_attenuation_db,
                conf["sensitivity_depth_m"],
                config,
            )
            sensitivity.append(
                {
                    "constant": name,
                    "default": default,
                    "value": value,
                    "mean_db": r["mean_db"],
                    "change_db": r["mean_db"] - base["mean_db"],
                }
            )
    per_m = [d["mean_db"] / d["depth_m"] for d in depths]
    out = {
        "settings": conf,
        "depths": depths,
        "default_db": base["mean_db"],
        "sensitivity": sensitivity,
        "db_per_m": per_m,
        "iso_db_per_m_500_1000": list(ISO_PER_M_DB),
    }
    units.clear()
    return out
