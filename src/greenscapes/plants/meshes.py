"""Per-species 3D tree and shrub meshes with porous foliage.

Geometry model
--------------
A plant stands on the ground plane z = 0 with its trunk base at the origin (metres, z up). The crown
is a solid of revolution with elliptical cross-sections: it occupies z ∈ [z_b, c] with total height
c = ``height_m``, crown base z_b = ``crown_base_ratio``·c and crown depth h_c = c − z_b. At relative
crown height t = (z − z_b)/h_c ∈ [0, 1] the cross-section is the ellipse

    (x/a)² + (y/b)² ≤ r(t)²,    r(t) = :func:`crown_radius_factor` ∈ [0, 1],

so the crown's bounding box is [−a, a] × [−b, b] × [z_b, c] for every shape.

Porous foliage
--------------
The crown is not a closed surface but a cloud of N square leaf cards (two triangles each) with a
one-sided total area equal to the species' leaf area density times the envelope volume,
A = LAD·V (V from :func:`crown_volume_m3`), so every card has side s = √(A/N). N is fixed by the
triangle budget. Card centres are uniform in the envelope volume and each card's orientation is a
uniformly random orthonormal frame, i.e. card normals are uniform on the sphere. The mean projected
area of such a card on any plane is s²/2, so the leaf projection function is G = 0.5 in every
direction and the expected gap fraction along a path of length L through the crown follows
Beer–Lambert, P = exp(−G·LAD·L) (up to the card-size granularity).

Extents
-------
Each card is translated rigidly (area and orientation unchanged) into the crown's bounding box, so
the mesh never overshoots (a, b, c); cards may protrude from the curved envelope by at most half a
card diagonal, s/√2. Five of the N cards are centred on the envelope's extreme points (±a, 0, z*),
(0, ±b, z*) and (0, 0, c), z* the height of the widest section; after the translation they touch
the bounding box, so the foliage extents equal (a, b, c) exactly and the remaining cards keep the
volume-uniform density.

Trunk and colours
-----------------
The trunk is a closed 12-sided cylinder of the breast-height diameter from the ground to 30 % of the
crown depth above the crown base (none for ``trunk_diameter_m`` = 0). Faces carry RGBA colours:
the foliage colour times a per-card brightness factor in [0.88, 1.12], and the trunk colour.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # imported where a mesh is built: trimesh takes ~0.5 s to import
    import trimesh

CROWN_SHAPES: tuple[str, ...] = ("ellipsoid", "paraboloid", "cylinder", "inverted_paraboloid", "cone")

# V / (π·a·b·h_c) = ∫₀¹ r(t)² dt per shape.
_VOLUME_FACTOR = {
    "ellipsoid": 2.0 / 3.0,
    "paraboloid": 0.5,
    "cylinder": 1.0,
    "inverted_paraboloid": 0.5,
    "cone": 1.0 / 3.0,
}
# Relative crown height t of the widest cross-section (r = 1).
_T_WIDEST = {"ellipsoid": 0.5, "paraboloid": 0.0, "cylinder": 0.5, "inverted_paraboloid": 1.0, "cone": 0.0}
_TRUNK_SECTIONS = 12
_TRUNK_INTO_CROWN = 0.3  # trunk top above the crown base, as a fraction of the crown depth
_MIN_CARDS = 16
_BRIGHTNESS_JITTER = 0.12
# Corner offsets (±u ± v) of a card, counter-clockwise in its (u, v) frame.
_CORNER_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


@dataclass(frozen=True, slots=True)
class TreeForm:
    """Crown envelope, foliage density, trunk and colours of one plant; validated on construction.

    Attributes
    ----------
    crown_shape : str
        One of :data:`CROWN_SHAPES`.
    a_m, b_m : float
        Crown semi-axes along x and y [m], > 0.
    height_m : float
        Total height c, ground (z = 0) to crown top [m], > 0.
    crown_base_ratio : float
        Crown base height / total height, in [0, 0.95); shrubs ≈ 0–0.1.
    lad_m2_m3 : float
        One-sided leaf area density of the crown [m²/m³], > 0 (typically 0.3–3).
    trunk_diameter_m : float
        Trunk diameter at breast height [m], 0 ≤ d < 2·min(a, b); 0 means no trunk.
    foliage_rgb, trunk_rgb : tuple of int
        sRGB colours, components in [0, 255].
    """

    crown_shape: str
    a_m: float
    b_m: float
    height_m: float
    crown_base_ratio: float
    lad_m2_m3: float
    trunk_diameter_m: float
    foliage_rgb: tuple[int, int, int] = (60, 120, 50)
    trunk_rgb: tuple[int, int, int] = (100, 75, 50)

    def __post_init__(self) -> None:
        if self.crown_shape not in CROWN_SHAPES:
            raise ValueError(f"unknown crown shape {self.crown_shape!r}; expected one of {CROWN_SHAPES}")
        for name in ("a_m", "b_m", "height_m", "lad_m2_m3"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite positive number, got {value!r}")
        if not 0.0 <= self.crown_base_ratio < 0.95:
            raise ValueError(f"crown_base_ratio must be in [0, 0.95), got {self.crown_base_ratio!r}")
        if not 0.0 <= self.trunk_diameter_m < 2.0 * min(self.a_m, self.b_m):
            raise ValueError(
                f"trunk_diameter_m must be in [0, 2·min(a_m, b_m)) = [0, {2.0 * min(self.a_m, self.b_m)}), "
                f"got {self.trunk_diameter_m!r}"
            )
        for name in ("foliage_rgb", "trunk_rgb"):
            rgb = getattr(self, name)
            if len(rgb) != 3 or not all(isinstance(v, int | np.integer) and 0 <= v <= 255 for v in rgb):
                raise ValueError(f"{name} must be three integers in [0, 255], got {rgb!r}")

    @property
    def crown_base_m(self) -> float:
        """Crown base height z_b = crown_base_ratio·c [m]."""
        return self.crown_base_ratio * self.height_m

    @property
    def crown_depth_m(self) -> float:
        """Vertical crown extent h_c = c·(1 − crown_base_ratio) [m]."""
        return self.height_m - self.crown_base_m


def crown_radius_factor(shape: str, t: np.ndarray) -> np.ndarray:
    """Relative horizontal radius r(t)/r_max of the crown envelope at relative crown height t.

    t = 0 is the crown base and t = 1 the crown top; r = 0 outside [0, 1].

    - ellipsoid: r(t) = √(1 − (2t − 1)²)  (widest at mid-crown)
    - paraboloid: r(t) = √(1 − t)  (widest at the base, pointed top)
    - cylinder: r(t) = 1
    - inverted_paraboloid: r(t) = √t  (widest at the top, pointed base)
    - cone: r(t) = 1 − t  (widest at the base)

    Parameters
    ----------
    shape : str
        One of :data:`CROWN_SHAPES`.
    t : numpy.ndarray
        Relative crown heights [-].

    Returns
    -------
    numpy.ndarray
        r(t) ∈ [0, 1], same shape as ``t``.
    """
    t = np.asarray(t, dtype=float)
    if shape == "ellipsoid":
        r = np.sqrt(np.clip(1.0 - (2.0 * t - 1.0) ** 2, 0.0, None))
    elif shape == "paraboloid":
        r = np.sqrt(np.clip(1.0 - t, 0.0, None))
    elif shape == "cylinder":
        r = np.ones_like(t)
    elif shape == "inverted_paraboloid":
        r = np.sqrt(np.clip(t, 0.0, None))
    elif shape == "cone":
        r = 1.0 - t
    else:
        raise ValueError(f"unknown crown shape {shape!r}; expected one of {CROWN_SHAPES}")
    return np.where((t >= 0.0) & (t <= 1.0), r, 0.0)


def crown_volume_m3(form: TreeForm) -> float:
    """Volume of the crown envelope, V = π·a·b·h_c·∫₀¹ r(t)² dt [m³], with h_c = c·(1 − crown_base_ratio).

    - ellipsoid: V = (2/3)·π·a·b·h_c
    - paraboloid and inverted_paraboloid: V = (1/2)·π·a·b·h_c
    - cylinder: V = π·a·b·h_c
    - cone: V = (1/3)·π·a·b·h_c
    """
    return _VOLUME_FACTOR[form.crown_shape] * np.pi * form.a_m * form.b_m * form.crown_depth_m


def _sample_envelope(form: TreeForm, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform in the crown envelope [m], by rejection from its bounding box."""
    acceptance = _VOLUME_FACTOR[form.crown_shape] * np.pi / 4.0
    batches, found = [], 0
    while found < n:
        size = (int(1.2 * (n - found) / acceptance) + 64, 3)
        q = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.0], size=size)
        q = q[q[:, 0] ** 2 + q[:, 1] ** 2 <= crown_radius_factor(form.crown_shape, q[:, 2]) ** 2]
        batches.append(q)
        found += len(q)
    q = np.concatenate(batches)[:n]
    return q * [form.a_m, form.b_m, form.crown_depth_m] + [0.0, 0.0, form.crown_base_m]


def _foliage(
    form: TreeForm, n_cards: int, side: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Corners (n_cards, 4, 3) [m] of square cards of side ``side`` [m], and RGBA colours (n_cards, 4)."""
    half = 0.5 * side
    z_wide = form.crown_base_m + _T_WIDEST[form.crown_shape] * form.crown_depth_m
    a, b, c = form.a_m, form.b_m, form.height_m
    anchors = np.array([[a, 0.0, z_wide], [-a, 0.0, z_wide], [0.0, b, z_wide], [0.0, -b, z_wide], [0, 0, c]])
    centres = np.concatenate([anchors, _sample_envelope(form, n_cards - len(anchors), rng)])
    # A uniformly random orthonormal in-plane frame (u, v): normals u × v uniform on the sphere.
    g = rng.standard_normal((n_cards, 2, 3))
    u = g[:, 0] / np.linalg.norm(g[:, 0], axis=1, keepdims=True)
    v = g[:, 1] - np.sum(g[:, 1] * u, axis=1, keepdims=True) * u
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    corners = centres[:, None, :] + half * np.einsum("kj,njd->nkd", _CORNER_SIGNS, np.stack([u, v], axis=1))
    # Rigid shift into the bounding box; a card fits it, so at most one of the two terms is non-zero.
    lo, hi = np.array([-a, -b, form.crown_base_m]), np.array([a, b, c])
    shift = np.maximum(lo - corners.min(axis=1), 0.0) - np.maximum(corners.max(axis=1) - hi, 0.0)
    corners += shift[:, None, :]
    brightness = rng.uniform(1.0 - _BRIGHTNESS_JITTER, 1.0 + _BRIGHTNESS_JITTER, size=(n_cards, 1))
    rgb = np.clip(np.rint(np.asarray(form.foliage_rgb, dtype=float) * brightness), 0, 255)
    return corners, np.column_stack([rgb, np.full(n_cards, 255.0)]).astype(np.uint8)


def tree_mesh(form: TreeForm, seed: int, max_triangles: int = 4000) -> trimesh.Trimesh:
    """Trunk + porous crown, z up, trunk base at the origin, metres, with per-face colours.

    Parameters
    ----------
    form : TreeForm
        Crown envelope, leaf area density, trunk and colours.
    seed : int
        Seed of ``numpy.random.default_rng``; the same (form, seed) gives bit-identical arrays.
    max_triangles : int
        Triangle budget. The trunk takes 48 triangles, the foliage N = ⌊(max_triangles − 48)/2⌋ cards
        of two triangles each (⌊max_triangles/2⌋ cards without a trunk).

    Returns
    -------
    trimesh.Trimesh
        Foliage cards first, then the trunk; not watertight. The one-sided foliage area is
        LAD·V [m²], each card a square of side s = √(LAD·V/N) [m].

    Raises
    ------
    ValueError
        If the budget leaves fewer than 16 cards, or the cards would not fit the crown.
    """
    import trimesh

    if isinstance(max_triangles, bool) or not isinstance(max_triangles, int | np.integer):
        raise ValueError(f"max_triangles must be an integer, got {max_triangles!r}")
    n_trunk = 4 * _TRUNK_SECTIONS if form.trunk_diameter_m > 0 else 0  # sides + two cap fans
    n_cards = (int(max_triangles) - n_trunk) // 2
    if n_cards < _MIN_CARDS:
        raise ValueError(f"max_triangles={max_triangles} leaves {n_cards} leaf cards; need ≥ {_MIN_CARDS}")

    side = float(np.sqrt(form.lad_m2_m3 * crown_volume_m3(form) / n_cards))
    if np.sqrt(2.0) * side > min(2.0 * form.a_m, 2.0 * form.b_m, form.crown_depth_m):
        raise ValueError(
            f"leaf cards of side {side:.3g} m do not fit the crown; raise max_triangles or lower lad_m2_m3"
        )

    corners, card_rgba = _foliage(form, n_cards, side, np.random.default_rng(seed))
    faces = (4 * np.arange(n_cards)[:, None, None] + np.array([[0, 1, 2], [0, 2, 3]])).reshape(-1, 3)
    vertices, colours = corners.reshape(-1, 3), np.repeat(card_rgba, 2, axis=0)
    if n_trunk:
        top = form.crown_base_m + _TRUNK_INTO_CROWN * form.crown_depth_m
        trunk = trimesh.creation.cylinder(
            radius=0.5 * form.trunk_diameter_m,
            segment=np.array([[0.0, 0.0, 0.0], [0.0, 0.0, top]]),
            sections=_TRUNK_SECTIONS,
        )
        faces = np.concatenate([faces, trunk.faces + len(vertices)])
        vertices = np.concatenate([vertices, trunk.vertices])
        colours = np.concatenate([colours, np.tile(np.array([*form.trunk_rgb, 255], np.uint8), (n_trunk, 1))])
    return trimesh.Trimesh(vertices=vertices, faces=faces, face_colors=colours, process=False)


def export_glb(mesh: trimesh.Trimesh, path: Path) -> None:
    """Write the mesh as binary glTF (GLB) with its colours.

    glTF stores colours per vertex (COLOR_0), so a copy of the mesh is unmerged (three vertices per
    face) and every face colour becomes exact vertex colours; positions are stored as float32. No
    material is written, so glTF viewers use the spec's default single-sided material.
    """
    import trimesh

    flat = mesh.copy()
    flat.unmerge_vertices()
    Path(path).write_bytes(trimesh.exchange.gltf.export_glb(flat))
