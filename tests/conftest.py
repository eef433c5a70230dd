"""Suite-wide settings: the disk cache of compiled tables lives in a folder of this test session."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest


@pytest.fixture(scope="session", autouse=True)
def _session_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """The suite neither reads nor fills the user's cache (``BT_MANIP_CACHE_DIR``, inherited by subprocesses)."""
    old = os.environ.get("BT_MANIP_CACHE_DIR")
    os.environ["BT_MANIP_CACHE_DIR"] = str(tmp_path_factory.mktemp("bt_manip_cache"))
    yield
    if old is None:
        os.environ.pop("BT_MANIP_CACHE_DIR", None)
    else:
        os.environ["BT_MANIP_CACHE_DIR"] = old
