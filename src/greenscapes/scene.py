"""The Scene: vegetation instances as structure-of-arrays plus the static site geometry.

Only this module turns instances into arrays. A Scene holds per instance its position, class,
species (index into the :class:`~greenscapes.plants.species.SpeciesLibrary`), attribute vector
z = [a, b, c, k_shade, k_bio, k_ac] and its scale multipliers (s_xy, s_z) relative to the initial
vector z₀ (z = z₀ with a, b multiplied by s_xy and c by s_z). The static part (site, masks,
viewpoints, library) is shared, never copied, by the scenes derived with :meth:`Scene.with_scales`
and :meth:`Scene.substituted`.

Initial sizes from a detected crown radius r: the species is drawn within the class from the
prior weights π_j (seeded), and the species' mean vector is scaled so that its mean crown radius
(a + b)/2 becomes r, s_xy = r / ((a_j + b_j)/2), with the height that goes with that crown in
measured trees of one species, s_z = s_xy^β (:func:`height_scale`, β = :data:`HEIGHT_EXPONENT`),
both clamped to [:data:`MIN_SCALE`, :data:`MAX_SCALE`] (a young tree is smaller, an old one larger,
than the species' mature median; the clamp keeps sizes within what the species reaches). A crown
drawn narrower than its species' (an allée tree, a young one) is thus not shrunk in height as much
as in spread.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from greenscapes.plants.species import PLANT_CLASSES, SpeciesLibrary, crown_ellipsoid
from greenscapes.site.raster import Masks
from greenscapes.site.site import Site
from greenscapes.viewpoint import Viewpoints

#: Bounds of the scale multipliers relative to a species' mature median size.
MIN_SCALE, MAX_SCALE = 0.3, 1.6
#: β of height ∝ (crown diameter)^β within a species: the least-squares slope of ln(height) on
#: ln(mean crown diameter) after removing each species' means, over the 14,214 trees of the 166
#: species with 30 or more measured in the USDA Urban Tree Database (McPherson, van Doorn & Peper
#: 2016, TS3; r = 0.88; park trees alone 0.70, street trees 0.74). Tested against the data.
HEIGHT_EXPONENT = 0.73


def height_scale(s_xy: np.ndarray) -> np.ndarray:
    """The height multiplier s_z = s_xy^β of a crown scaled by s_xy in spread (:data:`HEIGHT_EXPONENT`),
    clamped to [:data:`MIN_SCALE`, :data:`MAX_SCALE`]."""
    return np.clip(np.asarray(s_xy, dtype=float) ** HEIGHT_EXPONENT, MIN_SCALE, MAX_SCALE)


@dataclass(frozen=True)
class StaticScene:
    """What does not change while a layout is refined: the site and its rasters, the viewpoints
    and the species library."""

    site: Site
    masks: Masks
    viewpoints: Viewpoints
    library: SpeciesLibrary


@dataclass(frozen=True)
class Scene:
    """n instances (arrays of length n) and the shared static part.

    Attributes
    ----------
    xy_m
        (n, 2) positions, local metres.
    cls
        (n,) class index into PLANT_CLASSES.
    species
        (n,) species index into ``static.library``.
    z0
        (n, 6) initial attribute vectors (before scaling).
    scale
        (n, 2) multipliers (s_xy, s_z).
    static
        The shared site, masks, viewpoints and library.
    existing
        (n,) bool: a mapped tree kept standing: scored with the rest, never moved or refined
        (all False when not given).
    """

    xy_m: np.ndarray
    cls: np.ndarray
    species: np.ndarray
    z0: np.ndarray
    scale: np.ndarray
    static: StaticScene
    existing: np.ndarray = None  # type: ignore[assignment]  # set in __post_init__

    def __post_init__(self) -> None:
        flag = np.zeros(len(self.cls), dtype=bool) if self.existing is None else self.existing
        object.__setattr__(self, "existing", np.asarray(flag, dtype=bool).reshape(len(self.cls)))

    def __len__(self) -> int:
        return len(self.cls)

    @property
    def z(self) -> np.ndarray:
        """(n, 6) current attribute vectors: a, b × s_xy; c × s_z; k_shade, k_bio, k_ac as z₀."""
        z = self.z0.copy()
        z[:, :2] *= self.scale[:, :1]
        z[:, 2] *= self.scale[:, 1]
        return z

    def crown_radius_m(self) -> np.ndarray:
        """(n,) plan crown radius [m] of the current sizes: the mean of the semi-axes, (a + b)/2."""
        z = self.z
        return 0.5 * (z[:, 0] + z[:, 1])

    def crowns(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) crown centres [m] and (n, 3) semi-axes (a, b, h) [m] of the current sizes
        (:func:`~greenscapes.plants.species.crown_ellipsoid`)."""
        z = self.z
        cz, half = crown_ellipsoid(z[:, 2], self.static.library.crown_base_ratio[self.species])
        return np.column_stack([self.xy_m, cz]), np.column_stack([z[:, 0], z[:, 1], half])

    def with_scales(self, scale: np.ndarray) -> Scene:
        """A new scene with other scale multipliers (clamped to the bounds); static part shared."""
        return replace(
            self, scale=np.clip(np.asarray(scale, dtype=float).reshape(-1, 2), MIN_SCALE, MAX_SCALE)
        )

    def substituted(self, species: np.ndarray, scale: np.ndarray) -> Scene:
        """A new scene with other species and scale multipliers; static part shared.

        The one entry point of species substitution: z₀ becomes the new species' mean vector
        μ_j (never a caller's absolute z, which would apply the scales twice), ``scale`` is taken
        as given (the optimiser bounds it; no silent clipping), and every species must belong to
        its instance's class.

        Raises
        ------
        ValueError
            A species of another class, or a scale that is not finite and > 0.
        """
        lib = self.static.library
        species = np.asarray(species, dtype=np.int64).reshape(len(self))
        scale = np.asarray(scale, dtype=float).reshape(len(self), 2)
        if (lib.class_index[species] != self.cls).any():
            raise ValueError("a substituted species must belong to its instance's class")
        if not (np.isfinite(scale) & (scale > 0)).all():
            raise ValueError("scale multipliers must be finite and > 0")
        return replace(self, species=species, z0=lib.mu[species].copy(), scale=scale)


def draw_species(library: SpeciesLibrary, cls: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n,) species drawn within each instance's class with probabilities π_j."""
    out = np.zeros(len(cls), dtype=np.int64)
    for c in range(len(PLANT_CLASSES)):
        members = np.flatnonzero(cls == c)
        if len(members):
            candidates = library.of_class(PLANT_CLASSES[c])
            weights = library.weight[candidates] / library.weight[candidates].sum()
            out[members] = rng.choice(candidates, size=len(members), p=weights)
    return out


def build_scene(
    xy_m: np.ndarray,
    radius_m: np.ndarray,
    cls: np.ndarray,
    static: StaticScene,
    seed: int,
    species: np.ndarray | None = None,
    existing: np.ndarray | None = None,
) -> Scene:
    """A scene from instance positions, crown radii and classes (see the module docstring).

    Parameters
    ----------
    xy_m, radius_m, cls
        (n, 2) positions [m], (n,) crown radii [m], (n,) class indices.
    static
        The shared static part.
    seed
        Seeds the species draw.
    species
        (n,) species indices to use instead of drawing (−1 entries are drawn).
    existing
        (n,) bool, the mapped trees kept standing (see :class:`Scene`).
    """
    lib = static.library
    cls = np.asarray(cls, dtype=np.int64)
    drawn = draw_species(lib, cls, np.random.default_rng(seed))
    if species is not None:
        drawn = np.where(np.asarray(species) >= 0, species, drawn)
    z0 = lib.mu[drawn].copy()
    mean_radius = 0.5 * (z0[:, 0] + z0[:, 1])
    s = np.clip(np.asarray(radius_m, dtype=float) / mean_radius, MIN_SCALE, MAX_SCALE)
    return Scene(
        xy_m=np.asarray(xy_m, dtype=float).reshape(-1, 2),
        cls=cls,
        species=drawn,
        z0=z0,
        scale=np.column_stack([s, height_scale(s)]),
        static=static,
        existing=np.zeros(len(cls), dtype=bool) if existing is None else existing,
    )
