"""Shared fixtures of the core tests: the shipped config and EKG (built from the procthor data)."""

from __future__ import annotations

import numpy as np
import pytest

from dgn_ros.core.config import load_config
from dgn_ros.core.ekg import ExternalKnowledgeGraph


@pytest.fixture(scope="session")
def cfg():
    return load_config()


@pytest.fixture(scope="session")
def shipped_ekg():
    return ExternalKnowledgeGraph.load()


@pytest.fixture()
def ekg(shipped_ekg):
    return ExternalKnowledgeGraph.from_dict(shipped_ekg.to_dict())


def desc(rng: np.random.Generator, k: int, d: int = 32) -> np.ndarray:
    return rng.normal(size=(k, d)).astype(np.float32)
