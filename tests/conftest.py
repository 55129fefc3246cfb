"""Shared fixtures: locating ../shared data through environment variables."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def shared_path(env: str) -> Path:
    """Path named by ``env``; skip when unset, fail under CI=true."""
    value = os.environ.get(env)
    if value and Path(value).exists():
        return Path(value)
    reason = f"{env} is not set" if not value else f"{env}={value} does not exist"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"shared data missing under CI: {reason}")
    pytest.skip(f"needs shared data: {reason}")


@pytest.fixture(scope="session")
def cn_table_path() -> Path:
    return shared_path("UAVTRACK_CN_TABLE")


@pytest.fixture(scope="session")
def uav123_root() -> Path:
    return shared_path("UAVTRACK_UAV123")


@pytest.fixture(scope="session")
def fhog_vectors_path() -> Path:
    return shared_path("UAVTRACK_FHOG_VECTORS")
