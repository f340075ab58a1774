"""Where a pedestrian stands and which way they look: the :class:`Viewpoints` of a scene.

A plain data holder, below every stage: :mod:`greenscapes.layout.viewpoints` chooses them,
:mod:`greenscapes.scene` carries them and :mod:`greenscapes.sim.views` renders from them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Eye height of a standing pedestrian [m].
EYE_HEIGHT_M = 1.6


@dataclass(frozen=True, slots=True)
class Viewpoints:
    """k pedestrian standing points with their view directions.

    Attributes
    ----------
    xy_m
        (k, 2) standing points, local metres.
    azimuth_deg
        (k,) view direction [°] clockwise from north (0 = +y, 90 = +x).
    eye_height_m
        Eye height above the ground [m].
    """

    xy_m: np.ndarray
    azimuth_deg: np.ndarray
    eye_height_m: float = EYE_HEIGHT_M

    def __len__(self) -> int:
        return len(self.xy_m)
