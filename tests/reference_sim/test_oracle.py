"""LF-DEM oracle: t = 0 values to LF-DEM's printed precision; strain-0.05 rows loosely; LF-DEM's dt rule against its
own trajectory through the first contacts."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

T0_KEYS = {  # oracle key -> (our evaluate() key, component index or None)
    "shear_rate": ("shear_rate", None),
    "viscosity": ("viscosity", None),
    "viscosity_hydro": ("viscosity_hydro", None),
    "viscosity_repulsion": ("viscosity_repulsion", None),
    "stress_xx": ("stress", 0),
    "stress_xy": ("stress", 1),
    "stress_yy": ("stress", 2),
    "hydro_stress_xx": ("stress_hydro", 0),
    "hydro_stress_xy": ("stress_hydro", 1),
    "hydro_stress_yy": ("stress_hydro", 2),
    "repulsion_stress_xx": ("stress_repulsion", 0),
    "repulsion_stress_xy": ("stress_repulsion", 1),
    "repulsion_stress_yy": ("stress_repulsion", 2),
    "interacting_pairs": ("interacting_pairs", None),
}


def printed_tolerance(value: float) -> float:
    """Half a unit of the last of 6 printed significant digits, plus 1e-12."""
    if value == 0.0:
        return 1e-12
    exponent = math.floor(math.log10(abs(value)))
    return 0.5 * 10.0 ** (exponent - 5) + 1e-12


def _runs(oracle):
    for cname, case in oracle["cases"].items():
        for rname, run in case["runs"].items():
            yield cname, case, rname, run


def test_oracle_t0_all_values(oracle, oracle_params, validation_dir):
    from reference_sim import Simulation, read_lfdem_config

    checked = 0
    failures = []
    worst = 0.0
    for cname, case, rname, run in _runs(oracle):
        cfg = read_lfdem_config(validation_dir / case["config_file"])
        assert cfg.n == case["N"]
        assert cfg.phi == pytest.approx(case["phi"], rel=1e-9)
        sim = Simulation(cfg, oracle_params(oracle["parameters"], run["control"], run["value"]))
        ev = sim.evaluate()
        assert ev["contacts"]["total"] == 0
        assert ev["min_gap"] == pytest.approx(case["min_reduced_gap"], rel=1e-9)
        for key, expected in run["t0"].items():
            ours_key, comp = T0_KEYS[key]
            ours = ev[ours_key] if comp is None else ev[ours_key][comp]
            diff = abs(float(ours) - expected)
            worst = max(worst, diff / abs(expected) if expected else diff)
            checked += 1
            if diff > printed_tolerance(expected):
                failures.append(f"{cname}/{rname}/{key}: LF-DEM {expected}, ours {ours}")
    assert not failures, failures
    assert checked == 112
    assert worst < 5e-6


@pytest.mark.parametrize("case_run", ["a/s1", "a/s10", "a/r1", "a/r0.1", "e/s1", "e/s10", "e/r1", "e/r0.1"])
def test_oracle_strain_005_loose(oracle, oracle_params, validation_dir, case_run):
    """Rows at strain 0.05 with LF-DEM's own scheme (explicit Euler): time stepping and contacts; a few per cent
    (LF-DEM prints rounded values, and one contact event at a different step shifts e/s1 by about 1 %)."""
    from reference_sim import Simulation, read_lfdem_config

    cname, rname = case_run.split("/")
    case = oracle["cases"][cname]
    run = case["runs"][rname]
    row = run["at_strain_0.05_loose"]
    params = oracle_params(oracle["parameters"], run["control"], run["value"]).replace(integrator="euler")
    sim = Simulation(read_lfdem_config(validation_dir / case["config_file"]), params)
    snap = list(sim.run(strain=row["strain"], output_strain=row["strain"]))[-1]
    assert snap.strain == pytest.approx(row["strain"], abs=1e-12)
    assert snap.shear_rate == pytest.approx(row["shear_rate"], rel=0.02)
    assert snap.viscosity == pytest.approx(row["viscosity"], rel=0.02)
    # LF-DEM's contacts_per_particle is the coordination number 2 * contacts / N
    z = 2.0 * snap.contact_counts["total"] / case["N"]
    assert z == pytest.approx(row["contacts_per_particle"], abs=0.03)


@pytest.mark.slow
@pytest.mark.parametrize("case_run", ["e/s1", "e/s10", "e/r1", "e/r0.1"])
def test_implicit_springs_at_strain_005_against_converged_euler(oracle, oracle_params, validation_dir, case_run):
    """The default scheme (implicit springs, disp_max 1e-3) against explicit Euler converged in the step
    (disp_max 1e-3 / 32, tol 1e-10) at strain 0.05: viscosity within 0.5 %. LF-DEM's own Euler rows differ from the
    converged run by up to 2.8 % (e/s1), the explicit scheme's error at disp_max 1e-3."""
    from reference_sim import Simulation, read_lfdem_config

    cname, rname = case_run.split("/")
    case = oracle["cases"][cname]
    run = case["runs"][rname]
    strain = run["at_strain_0.05_loose"]["strain"]
    params = oracle_params(oracle["parameters"], run["control"], run["value"])
    cfg = read_lfdem_config(validation_dir / case["config_file"])
    ours = list(Simulation(cfg, params).run(strain=strain, output_strain=strain))[-1]
    fine = params.replace(integrator="euler", disp_max=params.disp_max / 32, solver_tol=1e-10)
    ref = list(Simulation(cfg, fine).run(strain=strain, output_strain=strain))[-1]
    assert ours.viscosity == pytest.approx(ref.viscosity, rel=5e-3)
    assert ours.shear_rate == pytest.approx(ref.shear_rate, rel=5e-3)
    assert abs(ours.contact_counts["total"] - ref.contact_counts["total"]) <= 2


@pytest.mark.parametrize("dt_sliding", ["previous", "current"])
def test_lfdem_dt_rule_reproduces_its_trajectory(oracle, oracle_params, validation_dir, dt_sliding):
    """LF-DEM's own run of case e/s1 printed every 0.001 strain (tests/fixtures/reference_sim/
    lfdem_e_s1_outputs_0.001): with LF-DEM's dt rule (``dt_sliding='previous'``, the sliding speed of the step
    before) our Euler follows it through the first contacts (strain 0.018-0.023) within 1e-3 in viscosity and
    shear rate with the same contact count at every row; taking the step's own sliding speed (``current``) leaves
    it at the first contact (4 % at 0.018). Before 0.018 there are no contacts and both agree to 6 digits."""
    import numpy as np

    from reference_sim import Simulation, read_lfdem_config

    lf = np.loadtxt(Path(__file__).parents[1] / "fixtures" / "reference_sim" / "lfdem_e_s1_outputs_0.001" /
                    "data_init_p_stress1r_shear.dat", comments="#")
    lf = lf[lf[:, 1] <= 0.023 + 1e-9]  # columns: 2 strain, 3 shear rate, 4 viscosity, 19 contact number z
    case = oracle["cases"]["e"]
    run = case["runs"]["s1"]
    params = oracle_params(oracle["parameters"], run["control"], run["value"]).replace(
        integrator="euler", dt_sliding=dt_sliding)
    sim = Simulation(read_lfdem_config(validation_dir / case["config_file"]), params)
    snaps = list(sim.run(strain=0.023, output_strain=0.001))
    assert [round(s.strain, 9) for s in snaps] == [round(s, 9) for s in lf[:, 1]]
    visc = np.array([s.viscosity for s in snaps]) / lf[:, 3] - 1.0
    rate = np.array([s.shear_rate for s in snaps]) / lf[:, 2] - 1.0
    z = np.array([2.0 * s.contact_counts["total"] / case["N"] for s in snaps])
    before = lf[:, 1] < 0.018 - 1e-9
    assert np.abs(visc[before]).max() < 1e-5 and np.abs(rate[before]).max() < 1e-5
    assert lf[~before, 18].max() > 0.0  # contacts form in the rows after
    if dt_sliding == "previous":
        assert np.abs(visc).max() < 1e-3 and np.abs(rate).max() < 1e-3
        assert np.allclose(z, lf[:, 18])
    else:
        assert abs(visc[~before][0]) > 0.02
