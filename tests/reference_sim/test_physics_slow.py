"""Physics sanity (slow): shear thinning below and thickening above the onset stress (stress control).

Run: .venv/bin/python -m pytest -m slow -s tests/reference_sim/test_physics_slow.py
"""

from __future__ import annotations

import time

import numpy as np
import pytest

STRESSES = (0.05, 0.2, 2.0, 20.0)


@pytest.mark.slow
def test_thinning_then_thickening_phi076():
    from reference_sim import Params, Simulation, random_configuration

    cfg = random_configuration(500, 0.76, seed=1)
    rows = {}
    for sigma in STRESSES:
        sim = Simulation(cfg, Params.preset("paper", control="stress", target=sigma))
        t = time.perf_counter()
        visc, z = [], []
        for snap in sim.run(strain=1.0, output_strain=0.01):
            if snap.strain > 0.3 + 1e-9:  # discard the start-up transient
                visc.append(snap.viscosity)
                z.append(2.0 * (snap.contact_counts["static"] + snap.contact_counts["sliding"]) / 500)
        rows[sigma] = (float(np.mean(visc)), float(np.mean(z)), sim.step, time.perf_counter() - t)
    print("\nsigma  mean viscosity (strain 0.3-1.0)  frictional z  steps  wall s")
    for sigma, (v, z, steps, wall) in rows.items():
        print(f"{sigma:6g}  {v:10.2f}  {z:6.3f}  {steps:7d}  {wall:7.1f}")
    eta = {s: r[0] for s, r in rows.items()}
    assert eta[0.05] > eta[0.2]  # shear thinning at low stress (repulsion-dominated)
    assert eta[20.0] > 1.5 * eta[0.2]  # shear thickening above the onset (sigma ~ 0.3)
    assert rows[20.0][1] > rows[0.2][1]  # driven by frictional contacts
