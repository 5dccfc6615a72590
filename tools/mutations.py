"""The mutations ``make mutate`` applies (docs/testing.md explains each and how to add one).

A mutation names a module of the package (its path inside ``src/armcal``), an exact piece of
its text (found exactly once), what replaces it, and the fast tests that must catch it
(pytest node ids or files, run from the repository root). Each is a mistake that would
change a figure armcal reports or break one of its contracts.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Mutation:
    id: str
    file: str  # inside src/armcal (calib/, models/, sim/, scenarios/ are linked in there)
    original: str
    mutated: str
    tests: tuple[str, ...]
    what: str  # the mistake, and the figure or contract it would change


T_YARD = "tests/test_yardstick.py::test_fast_yardstick_held_out_over_floor_is_one"
T_FLOOR = "tests/test_floor.py"
T_LM = "tests/test_lm.py"
T_KIN = "tests/test_kinematics.py"
T_UNITS = "tests/test_units.py"

MUTATIONS: tuple[Mutation, ...] = (
    # ---------------------------------------------------------------- the floor (yardstick)
    Mutation(
        "floor-without-reading-term", "calib/analysis/floor.py",
        "        return float(np.hypot(np.hypot(self.param_um, self.reading_um or 0.0), "
        "self.bias_um))",
        "        return float(np.hypot(self.param_um, self.bias_um))",
        (T_YARD,),
        "floor_um loses its reading term (multi-sphere's held-out/floor ratio 0.90 -> 1.46)"),
    Mutation(
        "floor-20-percent-low", "calib/analysis/floor.py",
        "        return float(np.hypot(np.hypot(self.param_um, self.reading_um or 0.0), "
        "self.bias_um))",
        "        return 0.8 * float(np.hypot(np.hypot(self.param_um, self.reading_um or 0.0), "
        "self.bias_um))",
        (T_YARD,),
        "floor_um 20 % too small: the yardstick's ratio would read 1.25"),
    Mutation(
        "floor-20-percent-high", "calib/analysis/floor.py",
        "        return float(np.hypot(np.hypot(self.param_um, self.reading_um or 0.0), "
        "self.bias_um))",
        "        return 1.2 * float(np.hypot(np.hypot(self.param_um, self.reading_um or 0.0), "
        "self.bias_um))",
        (T_YARD,),
        "floor_um 20 % too large: the yardstick's ratio would read 0.83"),
    Mutation(
        "floor-reading-noise-20-percent-low", "evaluation/scoring/case.py",
        '    fl = floor(problem, u, q_h, "heldout", joint_sigma=js, cov=cov, forces=f_h, '
        'term_cap=caps)',
        '    fl = floor(problem, u, q_h, "heldout", joint_sigma=0.8 * js, cov=cov, forces=f_h, '
        'term_cap=caps)',
        (T_YARD,),
        "the suites' floor evaluated with the readings' noise 20 % too small"),
    Mutation(
        "floor-force-term-without-cap", "evaluation/scoring/heldout.py",
        "    cap = np.radians(scenario.probe.max_shank_angle_deg)\n    rng = stream(seed, 83)",
        "    cap = 0.0\n    rng = stream(seed, 83)",
        ("tests/test_heldout.py::test_the_floors_force_term_is_the_cost_of_the_users_force",),
        "the floor's force term as if every contact normal lay along the stylus: no force term, "
        "the compliance models' floor too small (complete-rich held-out/floor back to 1.2)"),
    Mutation(
        "floor-reading-term-unaligned", "calib/analysis/floor.py",
        '    total = float(np.sum(B**2)) - float(np.sum(np.einsum("nia,nik->ank", Q, B) ** 2))',
        "    total = float(np.sum(B**2))",
        ("tests/test_floor.py::test_reading_term_matches_monte_carlo",),
        "floor_reading_um without the rigid alignment the held-out error has"),
    Mutation(
        "quantisation-step-over-sqrt3", "calib/analysis/floor.py",
        "    a = np.hypot(angle_noise, angle_step / np.sqrt(12))",
        "    a = np.hypot(angle_noise, angle_step / np.sqrt(3))",
        ("tests/test_floor.py::test_quantisation_is_a_uniform_error_over_one_count",),
        "an encoder count's quantisation error taken as +-1 count instead of +-1/2: the "
        "floor's reading term doubles for coarse encoders"),
    # ------------------------------------------------------------------ interval levels
    Mutation(
        "mean-interval-50-percent", "evaluation/reports/stats.py",
        "    t = float(stats.t.ppf(0.975, len(v) - 1))",
        "    t = float(stats.t.ppf(0.75, len(v) - 1))",
        ("tests/test_stats.py::test_mean_interval_covers_the_mean_95_percent_of_the_time",),
        "every report's mean +- 95 % half-width becomes a 50 % interval"),
    Mutation(
        "bootstrap-interval-50-percent", "evaluation/reports/stats.py",
        '                   n_resamples=n_resamples, method="percentile",',
        '                   n_resamples=n_resamples, method="percentile", confidence_level=0.5,',
        ("tests/test_stats.py::test_pooled_ratio_interval_covers_the_population_ratio",),
        "the yardstick's held-out/floor interval (and the design gain's) at 50 % instead of "
        "95 %"),
    # ----------------------------------------------------------------- the simulated truth
    Mutation(
        "harmonic-not-simulated", "models/encoder.py",
        "        for k in cfg.graduation_harmonics:",
        "        for k in cfg.graduation_harmonics[:-1]:",
        ("tests/test_models_arm.py::test_every_harmonic_the_scenario_lists_is_simulated",),
        "the last graduation harmonic a scenario lists is silently not simulated"),
    Mutation(
        "heldout-truth-without-force", "evaluation/scoring/heldout.py",
        "    return readings, arm.tip(q_true, forces), forces\n\n\ndef played_readings",
        "    return readings, arm.tip(q_true), forces\n\n\ndef played_readings",
        ("tests/test_heldout.py",),
        "the held-out truth ignores the probe force (1.9 um RMS on complete)"),
    Mutation(
        "heldout-loads-off-the-cap", "evaluation/scoring/heldout.py",
        "    cos_t = rng.uniform(np.cos(cap), 1.0, n)",
        "    cos_t = rng.uniform(-1.0, 1.0, n)",
        ("tests/test_heldout.py",),
        "held-out probe forces in any direction instead of within the shank cap"),
    Mutation(
        "statics-force-reversed", "sim/statics.py",
        "        f = self._jac[:, self.c_v].T @ force",
        "        f = -(self._jac[:, self.c_v].T @ force)",
        ("tests/test_heldout.py",),
        "the simulator pushes the probe against the probing force: every loaded truth"),
    # ----------------------------------------------------------------------- unit factors
    Mutation(
        "arcsecond-1e-3-off", "calib/units.py",
        "ARCSEC = np.pi / (180 * 3600)",
        "ARCSEC = 1.001 * np.pi / (180 * 3600)",
        (T_UNITS,),
        "every arcsecond (scenario noise, harmonics in files) 1e-3 off"),
    Mutation(
        "joint-millimetre-1e-3-off", "calib/units.py",
        "JOINT_FILE_PER_SI = np.array([1e3, 1.0, 1.0, 1.0])",
        "JOINT_FILE_PER_SI = np.array([1.001e3, 1.0, 1.0, 1.0])",
        (T_UNITS,),
        "the column reading d0_mm of every probe/joints file 1e-3 off"),
    Mutation(
        "parameter-millimetre-1e-3-off", "calib/kinematics/parameters.py",
        '    "length": ("_mm", 1e3, 1e-3),  # columns per mm',
        '    "length": ("_mm", 1.001e3, 1e-3),  # columns per mm',
        (T_UNITS,),
        "every length parameter of the calibration file 1e-3 off"),
    Mutation(
        "harmonic-arcsec-1e-3-off", "calib/kinematics/parameters.py",
        '    "fine_angle": ("_arcsec", 1.0 / ARCSEC, 1e-3),  # encoder harmonics; columns per mrad',
        '    "fine_angle": ("_arcsec", 1.001 / ARCSEC, 1e-3),  # encoder harmonics; columns per mrad',
        (T_UNITS,),
        "the encoder harmonics of the calibration file 1e-3 off"),
    Mutation(
        "artifact-radius-read-in-cm", "calib/problem/artifacts.py",
        '        spheres[lab] = finite_number(obj["radius_mm"], f"{source}: spheres.{lab}.radius_mm") / 1e3',
        '        spheres[lab] = finite_number(obj["radius_mm"], f"{source}: spheres.{lab}.radius_mm") / 1e2',
        (T_UNITS,),
        "the artifacts file's radii read as centimetres"),
    Mutation(
        "joints-csv-columns-swapped", "calib/io/joints.py",
        'JOINT_COLUMNS = ("d0_mm", "theta1_rad", "theta2_rad", "theta3_rad")',
        'JOINT_COLUMNS = ("d0_mm", "theta2_rad", "theta1_rad", "theta3_rad")',
        (T_UNITS,),
        "the probe/joints CSV contract: theta1 written under theta2's header (armcal reads "
        "its own files back, any other reader is wrong)"),
    Mutation(
        "mcap-tip-written-in-cm", "sim/dataset.py",
        '        "tip_mm": [float(v) for v in rec.tip * 1e3],',
        '        "tip_mm": [float(v) for v in rec.tip * 1e2],',
        ("tests/test_dataset_mcap.py",),
        "the dataset's true probe centres written in cm under tip_mm"),
    # ------------------------------------------------------------------------------ LM
    Mutation(
        "lm-without-rank-limit", "calib/problem/linearise.py",
        "        self.Sk, self.Vk = S[keep], Vt[keep]\n        self.g = U[:, keep].T @ r",
        "        self.Sk, self.Vk = S, Vt\n        self.g = U.T @ r",
        ("tests/test_lm.py::test_a_step_never_moves_along_a_direction_the_rank_rule_cuts",),
        "LM steps along directions the rank rule calls unidentifiable"),
    Mutation(
        "lm-accepts-every-step", "calib/solvers/lm.py",
        "            if np.isfinite(cost_new) and cost_new <= self.cost:",
        "            if np.isfinite(cost_new):",
        ("tests/test_lm.py::test_every_accepted_step_lowers_the_cost",),
        "LM takes steps that raise the cost (DH: its f ends 2 % higher)"),
    Mutation(
        "rank-rule-cut-1e-3-lower", "calib/linalg/subspace.py",
        "    keep = S > rcond * (S[0] if S.size else 0.0)",
        "    keep = S > 1e-3 * rcond * (S[0] if S.size else 0.0)",
        ("tests/test_identify.py::test_the_rank_rule_cuts_at_rcond_times_the_largest",),
        "the rank rule counts numerical noise as identifiable (every reported rank)"),
    # ------------------------------------------------------------ residuals and Jacobian
    Mutation(
        "sphere-residual-radius", "calib/problem/residuals.py",
        "        r[:ns] = dist - radii[self.sphere_of_row]",
        "        r[:ns] = dist - 1.001 * radii[self.sphere_of_row]",
        ("tests/test_lm.py::test_exact_data_recovers_truth_to_numerical_precision",),
        "the sphere residual against a radius 0.1 % off: f and every parameter"),
    Mutation(
        "length-residual-sign", "calib/problem/residuals.py",
        "        r[ns: ns + nl] = cl - self.length_values",
        "        r[ns: ns + nl] = cl + self.length_values",
        ("tests/test_lm.py::test_ball_bar_length_pins_column_scale",),
        "the calibrated-length residual: the ball bar no longer fixes the scale"),
    Mutation(
        "centre-jacobian-sign", "calib/problem/residuals.py",
        "            J[rows, c0 + 3 * self.sphere_of_row + ax] = -n[:, ax]",
        "            J[rows, c0 + 3 * self.sphere_of_row + ax] = n[:, ax]",
        ("tests/test_lm.py::test_exact_data_recovers_truth_to_numerical_precision",),
        "the Jacobian of the sphere residual in the centres: LM cannot converge"),
    # ------------------------------------------------------------------------ kinematics
    Mutation(
        "rpy-rotation-order", "calib/kinematics/models.py",
        '        rot("y", (ib, 1.0)),\n        rot("x", (ig, 1.0)),\n        trans("x", (ix, 1.0)),',
        '        rot("x", (ig, 1.0)),\n        rot("y", (ib, 1.0)),\n        trans("x", (ix, 1.0)),',
        ("tests/test_kinematics.py::test_rpy_matches_independent_matrices",),
        "the RPY convention Rz Ry Rx becomes Rz Rx Ry: every RPY parameter in every file"),
    Mutation(
        "column-scale-sign", "calib/kinematics/chain.py",
        "            mult = 1.0 + params[..., sc][..., None] if sc >= 0 else 1.0",
        "            mult = 1.0 - params[..., sc][..., None] if sc >= 0 else 1.0",
        ("tests/test_fastfk.py::test_fast_path_matches_the_numpy_reference",),
        "the column scale convention travel = (1 + scale) d0 flipped in the numpy chain (the "
        "reference FK and every Jacobian of rpy+/poe) but not in the compiled one"),
    Mutation(
        "scale-jacobian-without-travel", "calib/kinematics/chain.py",
        "                J[..., op.scale] += D[k] * joints[:, op.joint][:, None]",
        "                J[..., op.scale] += D[k]",
        ("tests/test_kinematics.py::test_parameter_jacobian_vs_finite_differences",),
        "the parameter Jacobian of the column scale (rpy+, poe): LM and every rank"),
    Mutation(
        "joint-jacobian-without-scale", "calib/kinematics/chain.py",
        "                mult = 1.0 + params[..., op.scale][..., None, None] if op.scale >= 0 "
        "else 1.0",
        "                mult = 1.0",
        ("tests/test_kinematics.py::test_joint_jacobian_vs_finite_differences",),
        "dP/dq ignores the column scale: the floor's reading term and the noise weights"),
    Mutation(
        "fast-kernel-rotation-sign", "calib/kinematics/fastfk.py",
        "    x = c3 * p0 - s3 * p1\n",
        "    x = c3 * p0 + s3 * p1\n",
        ("tests/test_fastfk.py::test_fast_path_matches_the_numpy_reference",),
        "the compiled FK of the population methods (GA, CMA-ES, DE) turns joint 3 wrongly"),
    Mutation(
        "numpy-twin-rotation-sign", "calib/kinematics/fk_numpy.py",
        "            x = c * P[i] - s * P[k]\n",
        "            x = c * P[i] + s * P[k]\n",
        ("tests/test_fk_backends.py::test_general_twin_bit_for_bit",),
        "the numpy FK of any chain arm (what `armcal calibrate --arm` runs on) turns every "
        "revolute joint wrongly"),
    Mutation(
        "numpy-twin-without-column-scale", "calib/kinematics/fk_numpy.py",
        "    p2 = p2 + d0 * k[_M0]\n",
        "    p2 = p2 + d0\n",
        ("tests/test_fk_backends.py::test_fast_path_twin_bit_for_bit",),
        "the numpy FK of the 1P3R models ignores the column scale (rpy+, poe): what a one-shot "
        "`armcal calibrate` fits"),
    # ------------------------------------------------------------------------ error terms
    Mutation(
        "encoder-term-sign", "calib/terms/model.py",
        '                bterms.append((index[f"encoder.{name}.a{k}"], col + 2 * (k - 1), -1.0))',
        '                bterms.append((index[f"encoder.{name}.a{k}"], col + 2 * (k - 1), 1.0))',
        ("tests/test_terms.py::test_encoder_term_is_the_reading_error",),
        "the harmonic convention (error = reading - true angle) flipped for the a_k: every "
        "harmonic_coef_error_arcsec and the files' a_k"),
    Mutation(
        "priors-without-geometry-projection", "calib/terms/priors.py",
        "    Ap, b = A - Q @ (Q.T @ A), r - Q @ (Q.T @ r)",
        "    Ap, b = A, r",
        ("tests/test_terms_calibration.py::test_priors_estimate_the_size_of_the_terms",),
        "the empirical-Bayes priors ignore what the geometry absorbs: tau per harmonic"),
    Mutation(
        "priors-never-hold", "calib/terms/priors.py",
        "        if lr[g] < LR_THRESHOLD:",
        "        if lr[g] < -1e300:",
        ("tests/test_terms_calibration.py::test_terms_the_data_do_not_show_are_held",),
        "term groups the data do not show are fitted anyway (term_priors_held, no-regression)"),
    # --------------------------------------------------------------------------- scoring
    Mutation(
        "heldout-error-unaligned", "evaluation/scoring/case.py",
        "    err = aligned_errors(predict(model, params, q_h, f_user), true_h)",
        "    err = np.linalg.norm(predict(model, params, q_h, f_user) - true_h, axis=-1)",
        ("tests/test_yardstick.py::test_heldout_error_does_not_see_the_base_frame",),
        "heldout_rms_um without the best rigid alignment (the base frame counts as error)"),
    Mutation(
        "uncalibrated-is-calibrated", "evaluation/scoring/case.py",
        "    err0 = aligned_errors(predict(model, problem.nominal, q_h, f_user), true_h)",
        "    err0 = aligned_errors(predict(model, params, q_h, f_user), true_h)",
        ("tests/test_yardstick.py::test_heldout_error_does_not_see_the_base_frame",),
        "uncalibrated_rms_um measured on the calibrated model"),
    Mutation(
        "dataset-key-without-seed", "evaluation/runs/suite.py",
        '                dkey = _digest({"scenario": sc_hash, "seed": seed})[:16]',
        '                dkey = _digest({"scenario": sc_hash})[:16]',
        ("tests/test_suite.py::test_cases_share_a_dataset_exactly_when_scenario_and_seed_do",),
        "cases of different seeds share one dataset: every seed repeats the first"),
    Mutation(
        "hash-covers-defaults", "scenarios/schema.py",
        '        if f.name == "source" or (v == _default_of(f) and not f.metadata.get("required")):',
        '        if f.name == "source":',
        ("tests/test_sim_scenario_config.py::test_hash_covers_only_what_differs_from_the_defaults",),
        "a key the schema gains with a default changes every dataset key (no resume)"),
    Mutation(
        "verdict-inconclusive-reversed", "evaluation/paper/rules.py",
        '        return "inconclusive" if hi_t - lo_t > resolution(paper, null, scale) else "confirmed"',
        '        return "inconclusive" if hi_t - lo_t < resolution(paper, null, scale) else "confirmed"',
        ("tests/test_paper_verdicts.py",),
        "the paper verdicts: wide intervals confirm, narrow ones are inconclusive"),
    # ------------------------------------------------- issue 19: bias, distribution, stops
    Mutation(
        "floor-bias-from-projected-jacobian", "calib/analysis/estimator.py",
        "    _, J = problem.data_jacobian(u, projected=False)\n    E = M[:nf",
        "    _, J = problem.data_jacobian(u, projected=True)\n    E = M[:nf",
        ("tests/test_terms_calibration.py::test_bias_response_is_the_refit_of_perturbed_readings",),
        "the bias of a held term group computed as if the data did not see it: floor_bias_um "
        "of every model with held groups (complete's held-out/floor back towards 1.4)"),
    Mutation(
        "chi-square-without-noncentrality", "calib/analysis/chisquare.py",
        "    d = np.zeros_like(w) if noncentrality is None else np.asarray(noncentrality, float)",
        "    d = np.zeros_like(w)",
        ("tests/test_floor.py::test_weighted_chi_square_points",),
        "the floor's predicted distribution ignores the bias's mean: floor_p05_um and "
        "floor_p95_um of every model with term priors"),
    Mutation(
        "iteration-cap-counts-as-converged", "calib/solvers/result.py",
        '    "iteration_cap": False,  # LM stopped at max_iterations',
        '    "iteration_cap": True,  # LM stopped at max_iterations',
        ("tests/test_calibrators.py::test_every_calibrator_says_why_it_stopped",),
        "a fit stopped at its iteration cap reported as converged (converged, the reports' "
        "and the CLI's flags)"),
    Mutation(
        "consistency-one-socket-mean", "evaluation/scoring/sockets.py",
        "    d = np.concatenate([p0 - p0.mean(axis=0), p1 - p1.mean(axis=0)])",
        "    d = np.concatenate([p0 - p0.mean(axis=0), p1 - p0.mean(axis=0)])",
        ("tests/test_real_data.py::test_metrics_against_a_hand_computation",),
        "the real-data consistency measured from the wrong socket's mean (every held-out "
        "consistency of armcal real-data, about the 50 mm socket distance)"),
    Mutation(
        "distance-error-in-mm", "evaluation/scoring/sockets.py",
        "    return float((np.linalg.norm(p0.mean(axis=0) - p1.mean(axis=0)) - distance) * 1e6)",
        "    return float((np.linalg.norm(p0.mean(axis=0) - p1.mean(axis=0)) - distance) * 1e3)",
        ("tests/test_real_data.py::test_metrics_against_a_hand_computation",),
        "the real-data distance error in mm where um is printed (every held-out distance "
        "error 1000x too small: any spec would beat the peer)"),
    Mutation(
        "diagnostics-level-per-family", "calib/analysis/diagnostics.py",
        "    each = level / max(n_families, 1)  # Bonferroni over the families\n",
        "    each = level\n",
        ("tests/test_diagnostics.py::test_false_alarms_on_in_span_data_stay_at_the_level",),
        "every family at the whole level again (some warning on about one adequate calibration "
        "in four)"),
    Mutation(
        "near-span-directions-tested", "calib/analysis/diagnostics.py",
        "NEAR_SPAN = 1e-3\n",
        "NEAR_SPAN = 0.0\n",
        ("tests/test_diagnostics.py::"
         "test_a_candidate_direction_the_model_nearly_spans_is_not_tested",),
        "directions a model nearly spans are F-tested (a direction in the span up to 3e-5 "
        "along the residual gets q = 2 and an F of about the whole residual)"),
    Mutation(
        "stylus-candidate-along-the-normal", "calib/analysis/diagnostics.py",
        '    across = n - s * np.einsum("ni,ni->n", s, n)[:, None]  # the force\'s part across it\n',
        "    across = n  # the force's part across it\n",
        ("tests/test_diagnostics.py::test_a_bending_stylus_and_an_out_of_round_ball_are_found",),
        "the stylus candidate is a radius change (in the span: a bending stylus goes unnamed)"),
    Mutation(
        "closing-check-own-label", "sim/probing.py",
        '    return [TouchTask(start + j, placement, j, t.label, "sphere", targets[j], normals[j],\n',
        '    return [TouchTask(start + j, placement, j, t.label + "c", "sphere", targets[j], normals[j],\n',
        ("tests/test_closing_check.py::"
         "test_simulate_and_calibrate_with_a_closing_check_fits_one_centre",),
        "the closing visit gets a centre of its own (the growth between the visits is absorbed "
        "again)"),
    Mutation(
        "drift-ignores-time-stamps", "calib/analysis/diagnostics.py",
        "    t = data.time_s\n",
        "    t = None\n",
        ("tests/test_time_stamps.py::"
         "test_a_growth_across_a_long_pause_is_found_with_the_time_stamps",),
        "the drift diagnostics regress on the row order although the data carry time "
        "stamps (a growth across a pause within each artifact's touches goes unwarned)"),
    Mutation(
        "probe-csv-drops-time-stamps", "calib/io/probes.py",
        '        extra_columns["time_s"] = data.time_s\n',
        "        pass\n",
        ("tests/test_time_stamps.py::"
         "test_time_stamps_round_trip_exactly_through_the_probe_csv",),
        "the probe CSV writer leaves out the touches' time stamps (armcal export loses them)"),
    Mutation(
        "guard-band-outside-the-mpe", "evaluation/certificate/decision.py",
        "    limit = mpe - u\n",
        "    limit = mpe + u\n",
        ("tests/test_certificate.py::test_decision_rule_guard_band",),
        "the certificate accepts up to MPE + U (no guard band: conformance claimed where "
        "ISO 14253-1 cannot prove it)"),
)
