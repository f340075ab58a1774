"""Shared fixtures: paths to ../shared/data and a cached Helsinki read."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

from greenscapes.config import SiteConfig
from greenscapes.site.features import ReadResult
from greenscapes.site.lot import LotSpec
from greenscapes.site.read import read_features
from greenscapes.site.site import Site, build_site
from tests.paths import HELSINKI, OSM_DIR, SHARED_DATA


def pytest_configure(config: pytest.Config) -> None:
    if not OSM_DIR.is_dir():
        raise pytest.UsageError(f"the shared data folder is missing: {SHARED_DATA}")
    # a cache of this session only (greenscapes.cache): the tests neither read nor fill the user's
    config.stash[_CACHE_DIR] = tempfile.mkdtemp(prefix="greenscapes-test-cache-")
    os.environ["GREENSCAPES_CACHE_DIR"] = config.stash[_CACHE_DIR]


def pytest_unconfigure(config: pytest.Config) -> None:
    if _CACHE_DIR in config.stash:
        shutil.rmtree(config.stash[_CACHE_DIR], ignore_errors=True)


_CACHE_DIR = pytest.StashKey[str]()


@pytest.fixture(scope="session")
def helsinki_read() -> ReadResult:
    return read_features(HELSINKI)


@pytest.fixture(scope="session")
def kaisaniemi(helsinki_read: ReadResult) -> Site:
    return build_site(helsinki_read, LotSpec.parse("relation/6627217"), SiteConfig())


@pytest.fixture(scope="session")
def vanha(helsinki_read: ReadResult) -> Site:
    return build_site(helsinki_read, LotSpec.parse("way/28238099"), SiteConfig())
