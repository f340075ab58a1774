"""Sun positions over a day at a site, as unit vectors in the local frame.

Time: the hours are local *apparent solar time* (AST, solar noon at 12:00). With the equation of
time E(d) [min] of the day of year d (Spencer 1971, ``pvlib.solarposition.equation_of_time_spencer71``)
and the longitude λ [° east],

    UTC = AST − λ/15 h − E(d)/60 h.

Position: ``pvlib.solarposition.get_solarposition`` (NREL SPA, ``nrel_numpy``) at those UTC instants
gives the apparent (refraction-corrected) elevation e and the azimuth A clockwise from true north.
Hours with e < ``min_elevation_deg`` are dropped (and recorded).

Frame: the local frame is the site's UTM grid (x east, y north of the grid, see
:class:`~greenscapes.geo.LocalFrame`). Grid north differs from true north by the meridian convergence
γ (``pyproj.Proj(crs).get_factors(λ, φ).meridian_convergence``; γ = 0 on the central meridian,
γ > 0 east of it in the northern hemisphere): a direction of true azimuth A has the grid bearing
A − γ. The unit vector toward the sun is therefore

    ŝ = (cos e·sin(A − γ), cos e·cos(A − γ), sin e).

Date: ``None`` means the summer solstice of the site's hemisphere in the fixed year
:data:`SOLSTICE_YEAR` (June 21 north of the equator, December 21 south of it), so that results are
reproducible.

Cache: :func:`sun_path` keeps its arrays in the on-disk cache of :mod:`greenscapes.cache` (kind
``sun_path``), keyed by the position, configuration, CRS, this module's code and the versions of
pvlib, pandas, numpy and pyproj; a cached path is bit-identical to a computed one, and reading it
spares importing pvlib and pandas (about 0.3 s of a command).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pyproj

from greenscapes.cache import Key, entry_path, load_arrays, package_versions, save_arrays
from greenscapes.errors import ConfigError
from greenscapes.geo import utm_epsg
from greenscapes.site.site import Site

if TYPE_CHECKING:
    import pandas as pd

#: Year of the default (solstice) date.
SOLSTICE_YEAR = 2025
#: Default hours [h, apparent solar time]: 9, 10, …, 17.
DEFAULT_HOURS_SOLAR: tuple[float, ...] = tuple(float(h) for h in range(9, 18))


@dataclass(frozen=True, slots=True)
class SunConfig:
    """When the sun is sampled.

    Attributes
    ----------
    date
        ISO date ``"YYYY-MM-DD"``, or ``None`` for the summer solstice of the site's hemisphere in
        :data:`SOLSTICE_YEAR`.
    hours_solar
        Hours of local apparent solar time, each in [0, 24), strictly increasing.
    min_elevation_deg
        Hours with the sun lower than this [°] are dropped; in [0, 90).
    """

    date: str | None = None
    hours_solar: tuple[float, ...] = DEFAULT_HOURS_SOLAR
    min_elevation_deg: float = 5.0

    def __post_init__(self) -> None:
        if self.date is not None:
            try:
                dt.date.fromisoformat(self.date)
            except (TypeError, ValueError):
                raise ConfigError(f"sun date {self.date!r} is not an ISO date such as 2025-06-21") from None
        hours = np.asarray(self.hours_solar, dtype=float)
        if hours.ndim != 1 or len(hours) == 0:
            raise ConfigError("sun hours_solar must list at least one hour")
        if not np.all(np.isfinite(hours)) or np.any((hours < 0) | (hours >= 24)):
            raise ConfigError(f"sun hours_solar must lie in [0, 24) h, got {list(self.hours_solar)}")
        if np.any(np.diff(hours) <= 0):
            raise ConfigError(f"sun hours_solar must be strictly increasing, got {list(self.hours_solar)}")
        if not (np.isfinite(self.min_elevation_deg) and 0.0 <= self.min_elevation_deg < 90.0):
            raise ConfigError(f"sun min_elevation_deg must lie in [0, 90), got {self.min_elevation_deg}")

    def resolved_date(self, lat_deg: float) -> dt.date:
        """The date: the configured one, else June 21 (lat ≥ 0) or December 21 of :data:`SOLSTICE_YEAR`."""
        if self.date is not None:
            return dt.date.fromisoformat(self.date)
        return dt.date(SOLSTICE_YEAR, 6 if lat_deg >= 0 else 12, 21)


@dataclass(frozen=True)
class SunPath:
    """The sun at the kept hours (k of them) of one day.

    Attributes
    ----------
    date
        The day.
    hours
        (k,) kept hours [h, apparent solar time].
    elevation_deg, azimuth_deg
        (k,) apparent elevation [°] and azimuth clockwise from true north [°].
    vectors
        (k, 3) unit vectors toward the sun in the local frame (x east, y north of the UTM grid, z up).
    convergence_deg
        Meridian convergence γ at the site [°]: grid bearing = true azimuth − γ.
    dropped_hours
        Hours of the configuration left out because the sun was below the minimum elevation.
    """

    date: dt.date
    hours: np.ndarray
    elevation_deg: np.ndarray
    azimuth_deg: np.ndarray
    vectors: np.ndarray
    convergence_deg: float
    dropped_hours: tuple[float, ...] = field(default=())

    def __len__(self) -> int:
        return len(self.hours)


def utc_of_solar_time(date: dt.date, hours_solar: np.ndarray, lon_deg: float) -> pd.DatetimeIndex:
    """UTC instants of apparent solar times: UTC = AST − λ/15 − E(d)/60 [h].

    E(d) [min] is the equation of time of the day of year d (Spencer 1971), evaluated once for the
    day (it changes by < 0.5 min a day).
    """
    import pandas as pd
    import pvlib

    doy = date.timetuple().tm_yday
    eot_min = float(pvlib.solarposition.equation_of_time_spencer71(doy))
    offset_h = np.asarray(hours_solar, dtype=float) - lon_deg / 15.0 - eot_min / 60.0
    midnight = pd.Timestamp(date.isoformat(), tz="UTC")
    return pd.DatetimeIndex(midnight + pd.to_timedelta(offset_h * 3600.0, unit="s"))


def meridian_convergence_deg(lon_deg: float, lat_deg: float, epsg: int) -> float:
    """Meridian convergence γ [°] of the projection ``epsg`` at (λ, φ): true north has grid bearing −γ."""
    factors = pyproj.Proj(f"EPSG:{epsg}").get_factors(lon_deg, lat_deg)
    return float(factors.meridian_convergence)


def sun_vectors(elevation_deg: np.ndarray, azimuth_deg: np.ndarray, convergence_deg: float) -> np.ndarray:
    """(k, 3) unit vectors toward the sun: (cos e·sin(A − γ), cos e·cos(A − γ), sin e)."""
    e = np.radians(np.asarray(elevation_deg, dtype=float))
    bearing = np.radians(np.asarray(azimuth_deg, dtype=float) - convergence_deg)
    return np.column_stack([np.cos(e) * np.sin(bearing), np.cos(e) * np.cos(bearing), np.sin(e)])


def sun_path(
    lon_deg: float, lat_deg: float, config: SunConfig, epsg: int | None = None, cache: bool = True
) -> SunPath:
    """The sun over the configured hours at (λ, φ) (see the module docstring).

    Parameters
    ----------
    lon_deg, lat_deg
        Site longitude and latitude [°] (WGS 84).
    config
        Date, hours and minimum elevation.
    epsg
        Projected CRS of the local frame; default the UTM zone of the point, as
        :meth:`~greenscapes.geo.LocalFrame.for_lonlat` chooses it.
    cache
        Read the arrays from the on-disk cache when a path of the same inputs is stored there,
        else compute and store them (module docstring).
    """
    if not (-180.0 <= lon_deg <= 180.0 and -90.0 < lat_deg < 90.0):
        raise ConfigError(f"site position ({lon_deg}, {lat_deg}) is not a longitude/latitude in degrees")
    date = config.resolved_date(lat_deg)
    epsg = epsg if epsg is not None else utm_epsg(lon_deg, lat_deg)
    entry = entry_path(_path_key(lon_deg, lat_deg, config, epsg)) if cache else None
    arrays = None if entry is None else load_arrays(entry)
    names = ("hours", "elevation_deg", "azimuth_deg", "vectors", "convergence_deg", "dropped_hours")
    if arrays is None or any(n not in arrays for n in names):
        arrays = dict(zip(names, _compute(lon_deg, lat_deg, date, config, epsg), strict=True))
        if entry is not None:
            save_arrays(entry, arrays)
    return SunPath(
        date=date,
        hours=arrays["hours"],
        elevation_deg=arrays["elevation_deg"],
        azimuth_deg=arrays["azimuth_deg"],
        vectors=arrays["vectors"],
        convergence_deg=float(arrays["convergence_deg"]),
        dropped_hours=tuple(float(h) for h in arrays["dropped_hours"]),
    )


def _compute(
    lon_deg: float, lat_deg: float, date: dt.date, config: SunConfig, epsg: int
) -> tuple[np.ndarray, ...]:
    """Kept hours, elevations, azimuths, vectors, the convergence (0-d) and the dropped hours."""
    import pvlib

    hours = np.asarray(config.hours_solar, dtype=float)
    position = pvlib.solarposition.get_solarposition(
        utc_of_solar_time(date, hours, lon_deg), lat_deg, lon_deg
    )
    elevation = position["apparent_elevation"].to_numpy(dtype=float)
    azimuth = position["azimuth"].to_numpy(dtype=float)
    keep = elevation >= config.min_elevation_deg
    gamma = meridian_convergence_deg(lon_deg, lat_deg, epsg)
    vectors = sun_vectors(elevation[keep], azimuth[keep], gamma)
    return hours[keep], elevation[keep], azimuth[keep], vectors, np.array(gamma), hours[~keep]


def _path_key(lon_deg: float, lat_deg: float, config: SunConfig, epsg: int) -> Key:
    """Everything the arrays of :func:`sun_path` depend on (the date follows from the config)."""
    return (
        Key("sun_path")
        .sources(__file__)
        .value("versions", package_versions(("pvlib", "pandas", "numpy", "pyproj")))
        .value("position", [float(lon_deg), float(lat_deg), int(epsg)])
        .value("config", dataclasses.asdict(config))
    )


def site_sun_path(site: Site, config: SunConfig) -> SunPath:
    """:func:`sun_path` at the lot centroid (the local origin) in the site's frame."""
    lon, lat = site.frame.local_to_lonlat(np.zeros((1, 2)))[0]
    return sun_path(float(lon), float(lat), config, epsg=site.frame.epsg)
