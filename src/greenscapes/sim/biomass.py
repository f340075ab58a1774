"""Above-ground biomass of a scene: k_bio × canopy volume per instance (METHODS.md)."""

from __future__ import annotations

import numpy as np

from greenscapes.scene import Scene


def biomass_kg(scene: Scene) -> np.ndarray:
    """(n,) above-ground dry biomass [kg] of each instance.

    B_i = k_bio,i · (4/3)·π·a_i·b_i·h_i, h_i = c_i·(1 − ρ_j)/2 the crown's half-height
    (:meth:`~greenscapes.scene.Scene.crowns`), with z = [a, b, c, k_shade, k_bio, k_ac] after scaling
    and ρ_j the crown-base ratio of the instance's species: the same canopy volume through which k_bio
    was calibrated on measured trees (Jenkins et al. 2003).
    """
    _, axes = scene.crowns()
    return scene.z[:, 4] * (4.0 / 3.0) * np.pi * axes[:, 0] * axes[:, 1] * axes[:, 2]
