"""3D stability (slow): spheres at phi 0.55 and sigma 10 sheared to strain 2, the regime of the issue's
3D void study (strongly thickened: viscosity 100-600, frictional z about 2.5).

Run: .venv/bin/python -m pytest -m slow -s tests/reference_sim/test_physics_slow_3d.py
"""

from __future__ import annotations

import time

import numpy as np
import pytest


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["implicit_springs", "euler"])
def test_phi055_sigma10_to_strain_2_is_stable(integrator):
    from reference_sim import Params, Simulation3D, random_configuration_3d

    n = 200
    sim = Simulation3D(random_configuration_3d(n, 0.55, seed=1),
                       Params.preset("paper", control="stress", target=10.0, integrator=integrator))
    t = time.process_time()
    visc, z, worst = [], [], 0.0
    for snap in sim.run(strain=2.0, output_strain=0.05):
        assert np.all(np.isfinite(snap.positions)) and np.all(np.isfinite(snap.velocities))
        assert np.all(np.isfinite(snap.stress)) and np.isfinite(snap.shear_rate)
        assert snap.stress[1] == pytest.approx(10.0, rel=1e-9)
        worst = max(worst, snap.max_overlap)
        if snap.strain > 0.5 + 1e-9:
            visc.append(snap.viscosity)
            z.append(2.0 * snap.contact_counts["total"] / n)
    cpu = time.process_time() - t
    print(f"\n{integrator}, N {n}, phi 0.55, sigma 10: {sim.step} steps to strain 2, CPU {cpu:.0f} s "
          f"({sim.step / cpu:.0f} steps/s); "
          f"strain 0.5-2: viscosity {np.mean(visc):.0f} ({min(visc):.0f}-{max(visc):.0f}), z {np.mean(z):.2f}, "
          f"max overlap {worst:.4f} a; {sim.stats}")
    assert sim.strain == pytest.approx(2.0, abs=1e-12)
    assert worst < 0.1
    assert np.mean(z) > 1.0 and np.mean(visc) > 20.0  # thickened by frictional contacts, as in 2D
