"""The report's error-term sections: computed from the records, absent without terms."""

from __future__ import annotations

import numpy as np
from integrity_data import as_run_folder

from armcal.evaluation.reports.report import write_report
from armcal.evaluation.reports.terms import floors_table, mass_table, recovery_table


def _records():
    rng = np.random.default_rng(3)
    out = []
    for seed in (1, 2, 3):
        for variant in ("complete", "complete-rich"):
            for model in ("rpy+", "rpy+:compliance,encoder4"):
                terms = ":" in model
                h = float(rng.uniform(2.0, 4.0)) if terms else float(rng.uniform(20, 30))
                r = {"case_id": f"{model}-{variant}-s{seed}", "status": "ok", "model": model,
                     "method": "lm", "seed": seed, "variant": variant, "axes": {},
                     "heldout_rms_um": h, "floor_um": 2.0 + seed * 0.1,
                     "deflection_field_um": 16.0, "encoder_curve_arcsec": 3.5,
                     "deflection_error_um": 0.6 if terms else 16.0,
                     "encoder_error_arcsec": 1.0 if terms else 3.5}
                if terms:
                    r.update({"floor_lsq_um": 10.0 + seed, "term_priors_held":
                              ["encoder.harmonic2"], "harmonic_coef_error_arcsec": 0.5,
                              "mass_sensitivity_heldout_um": {"link1x0.8": h + 0.1,
                                                               "allx1.2": h + 1.0}})
                out.append(r)
    return out


def _row(table: str, *first_cells: str) -> list[str]:
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[:len(first_cells)] == list(first_cells):
            return cells
    raise AssertionError(f"no row {first_cells} in\n{table}")


def test_floors_table_is_rms_over_seeds_beside_both_floors():
    recs = _records()
    cells = _row(floors_table(recs), "rpy+:compliance,encoder4")
    mine = [r for r in recs if r["model"] == "rpy+:compliance,encoder4"
            and r["variant"] == "complete"]
    h = np.sqrt(np.mean([r["heldout_rms_um"] ** 2 for r in mine]))
    assert cells[1] == f"{h:.2f} / 2.20 / 12.00"  # floor_lsq 10 + seed
    # a geometric model has one floor: plain least squares is the estimator used
    assert _row(floors_table(recs), "rpy+")[2].endswith("/ 2.20 / 2.20")


def test_recovery_and_mass_tables_show_the_records():
    recs = _records()
    row = _row(recovery_table(recs), "complete", "-", "rpy+:compliance,encoder4")
    assert row[5:9] == ["16.00", "0.60", "3.50", "1.00"] and row[-1] == "encoder.harmonic2"
    assert _row(recovery_table(recs), "complete", "-", "rpy+")[-1] == "(no terms)"
    mass = mass_table(recs)
    head = mass.splitlines()[0]
    assert head.index("link1 × 0.8") < head.index("all × 1.2")
    mine = [r["heldout_rms_um"] for r in recs if r["model"] == "rpy+:compliance,encoder4"
            and r["variant"] == "complete-rich"]
    row = _row(mass, "complete-rich", "-", "rpy+:compliance,encoder4")
    assert row[-1].startswith(f"{np.mean(mine) + 1.0:.2f} ±")
    assert mass_table([r for r in recs if ":" not in r["model"]]) is None


def test_report_has_term_sections_only_with_terms(tmp_path):
    for name, recs in (("terms", _records()),
                       ("plain", [r for r in _records() if ":" not in r["model"]])):
        d = tmp_path / name
        as_run_folder(d, recs)
        text = write_report(d).read_text()
        sections = ("## Error terms: what each term recovers",
                    "## Floors by model spec and scenario", "## Sensitivity to the mass model")
        assert all((s in text) == (name == "terms") for s in sections)
        assert ((d / "terms.png").exists()) == (name == "terms")
