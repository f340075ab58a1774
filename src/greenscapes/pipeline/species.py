"""``greenscapes species show``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from greenscapes.export.manifest import manifest
from greenscapes.export.outdir import check_output_dir, staged_output, write_json


def run_species_show(name: str, out_dir: Path, seed: int = 0, overwrite: bool = False) -> dict[str, Any]:
    """``greenscapes species show``: mesh (GLB), picture, acoustic descriptors, kernel plot."""
    from greenscapes.plants.acoustic_descriptors import AcousticParams, cached_descriptors
    from greenscapes.plants.meshes import export_glb, tree_mesh
    from greenscapes.plants.species import load_library
    from greenscapes.report.plots import plot_species_kernels, render_mesh

    check_output_dir(out_dir, "species show", overwrite)
    lib = load_library()
    j = lib.index(name)
    sp = lib.species[j]
    mesh = tree_mesh(sp.form(), seed)
    params = AcousticParams()
    descriptors = cached_descriptors(mesh, params)
    record = {"species": sp.name, "mesh_seed": seed, "triangles": len(mesh.faces), **descriptors.to_json()}
    with staged_output(out_dir, "species show", overwrite) as stage:
        export_glb(mesh, stage / f"{sp.slug}.glb")
        render_mesh(mesh, stage / f"{sp.slug}.png", title=f"{sp.name} ({sp.common_name})")
        plot_species_kernels(lib, j, stage / "kernels_pca.png")
        write_json(stage / "descriptors.json", record)
        write_json(
            stage / "manifest.json", manifest("species show", params, [], seed=seed) | {"species": sp.name}
        )
    return record
