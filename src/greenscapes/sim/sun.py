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
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import pvlib
import pyproj

from greenscapes.errors import ConfigError
from greenscapes.geo import utm_epsg
from greenscapes.site.site import Site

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


def sun_path(lon_deg: float, lat_deg: float, config: SunConfig, epsg: int | None = None) -> SunPath:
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
    """
    if not (-180.0 <= lon_deg <= 180.0 and -90.0 < lat_deg < 90.0):
        raise ConfigError(f"site position ({lon_deg}, {lat_deg}) is not a longitude/latitude in degrees")
    date = config.resolved_date(lat_deg)
    hours = np.asarray(config.hours_solar, dtype=float)
    position = pvlib.solarposition.get_solarposition(
        utc_of_solar_time(date, hours, lon_deg), lat_deg, lon_deg
    )
    elevation = position["apparent_elevation"].to_numpy(dtype=float)
    azimuth = position["azimuth"].to_numpy(dtype=float)
    keep = elevation >= config.min_elevation_deg
    gamma = meridian_convergence_deg(
        lon_deg, lat_deg, epsg if epsg is not None else utm_epsg(lon_deg, lat_deg)
    )
    return SunPath(
        date=date,
        hours=hours[keep],
        elevation_deg=elevation[keep],
        azimuth_deg=azimuth[keep],
        vectors=sun_vectors(elevation[keep], azimuth[keep], gamma),
        convergence_deg=gamma,
        dropped_hours=tuple(float(h) for h in hours[~keep]),
    )


def site_sun_path(site: Site, config: SunConfig) -> SunPath:
    """:func:`sun_path` at the lot centroid (the local origin) in the site's frame."""
    lon, lat = site.frame.local_to_lonlat(np.zeros((1, 2)))[0]
    return sun_path(float(lon), float(lat), config, epsg=site.frame.epsg)
