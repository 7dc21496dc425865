"""Shared fixtures: the LF-DEM oracle (the copy in tests/fixtures/validation of shared/validation)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

VALIDATION = Path(__file__).resolve().parents[1] / "fixtures" / "validation"


@pytest.fixture(scope="session")
def oracle() -> dict:
    path = VALIDATION / "lfdem_t0.json"
    assert path.exists(), f"LF-DEM oracle missing: {path}"
    return json.loads(path.read_text())


@pytest.fixture(scope="session")
def validation_dir() -> Path:
    return VALIDATION


@pytest.fixture(scope="session")
def oracle_params():
    """Params matching the oracle's stated LF-DEM parameters: oracle_params(parameters, control, value)."""
    return _oracle_params


def _oracle_params(case_params: dict, control: str, value: float):
    from reference_sim import Params

    return Params.preset(
        "lfdem",
        control=control,
        target=value,
        lub_max_gap=case_params["lub_max_gap"],
        lub_reduce_parameter=case_params["lub_reduce_parameter (delta)"],
        repulsive_length=case_params["repulsive_length (lambda_D)"],
        mu=case_params["mu"],
        kn=case_params["kn"],
        kt_ratio=case_params["kt"] / case_params["kn"],
        contact_relaxation_time=case_params["contact_relaxation_time"],
        sd_coeff=case_params["one_body_drag (sd_coeff)"],
    )
