import itertools

import numpy as np
from skimage.color import deltaE_cie76, rgb2lab

from greenscapes.site.classes import REGION_CLASSES
from greenscapes.site.raster import PALETTE_RGB


def test_every_pair_of_palette_colours_is_far_apart_in_cielab() -> None:
    names = list(PALETTE_RGB)
    lab = rgb2lab(np.array([PALETTE_RGB[n] for n in names], dtype=float)[None] / 255.0)[0]
    worst = min(deltaE_cie76(lab[i], lab[j]) for i, j in itertools.combinations(range(len(names)), 2))
    assert worst >= 25.0


def test_palette_covers_regions_and_canopy() -> None:
    assert set(REGION_CLASSES) | {"existing_tree", "large_tree", "small_tree", "shrub"} == set(PALETTE_RGB)
