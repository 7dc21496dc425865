"""Slow: regenerate the LAMMPS fixtures with the real lammps wheel and check the reader on them."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from cfntool import Box
from cfntool.contacts import find_contacts
from cfntool_plugins.lammps import open_lammps

FIX = Path(__file__).parent / "fixtures" / "lammps"
sys.path.insert(0, str(FIX))
generate = importlib.import_module("generate")

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:.*strain is unwrapped")]


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    if importlib.util.find_spec("lammps") is None or not generate.lammps_available():
        pytest.skip("the lammps module is not importable (pip install 'lammps[mpi]==2025.7.22.4.0' to run this)")
    return generate.generate(tmp_path_factory.mktemp("lammps"))


@pytest.mark.parametrize("sub, name", [("2d", "shear.lammpstrj"), ("3d", "shear3d.lammpstrj")])
def test_regenerated_fixture_reads_and_matches(regenerated, sub, name, monkeypatch, tmp_path):
    monkeypatch.setenv("CFNTOOL_CACHE_DIR", str(tmp_path))
    new = open_lammps(str(regenerated[sub] / name), mu=0.5)
    old = open_lammps(str(FIX / sub / name), mu=0.5)
    assert [f.step for f in new] == [f.step for f in old]
    for a, b in zip(new, old):
        assert a.box == b.box and np.array_equal(a.ids, b.ids)
        assert np.allclose(a.positions, b.positions, atol=1e-6)
        if a.step:  # the fix deform lag: contacts were computed with the previous step's tilt
            tilt = a.box.tilt.copy()
            tilt[0] -= 1.0 * a.box.lengths[1] * 1e-3
            lagged = Box(a.box.lengths, a.box.origin, a.box.periodic, tilt)
        else:
            lagged = a.box
        assert np.array_equal(find_contacts(a.positions, a.radii, lagged), a.contacts.pairs)
    if sub == "2d":
        for other in ("shear.lammpstrj.gz", "shear.bin", "shear_scaled.dump", "shear_unwrapped.lammpstrj"):
            assert len(open_lammps(str(regenerated[sub] / other), contacts="none")) == 3
