"""The only place that composes the stages: one module per command; the CLI calls these functions.

- :mod:`.site`: loading a site (every command) and ``greenscapes site``;
- :mod:`.propose`, :mod:`.evaluate`, :mod:`.species`: the commands of those names;
- :mod:`.scenes`: a named style's scene in one call, for benchmarks and tests.
"""

from greenscapes.pipeline.evaluate import EvaluateRequest, read_profile, run_evaluate
from greenscapes.pipeline.propose import ProposeRequest, run_propose
from greenscapes.pipeline.scenes import style_scene
from greenscapes.pipeline.site import DEMO_LOT, DEMO_SITE, LoadedSite, load_site, run_site, write_site
from greenscapes.pipeline.species import run_species_show

__all__ = [
    "DEMO_LOT",
    "DEMO_SITE",
    "EvaluateRequest",
    "LoadedSite",
    "ProposeRequest",
    "load_site",
    "read_profile",
    "run_evaluate",
    "run_propose",
    "run_site",
    "run_species_show",
    "style_scene",
    "write_site",
]
