"""``greenscapes batch``: every lot of a district designed on Dask (see :mod:`.runner`).

Modules, one job each: :mod:`.lots` (which lots), :mod:`.keys` (seeds and resume records),
:mod:`.task` (one lot), :mod:`.merge` (summary.csv, the district's layout and inventory),
:mod:`.city_scene` (the instanced scene.glb), :mod:`.city_map` (the map picture), :mod:`.runner`
(the command).
"""
