"""Scenario suites: a base scenario, grid axes, models x methods x seeds -> cases.

Suite TOML::

    name = "noise"
    description = "accuracy vs encoder noise"
    base = "multi-sphere"            # built-in scenario name, or a path relative to this file
    seeds = [1, 2, 3]
    models = ["rpy", "dh"]
    methods = ["lm"]

    [overrides]                      # applied to the base scenario (dotted keys allowed)
    "compliance.enabled" = false

    [grid]                           # cartesian product over scenario fields (dotted keys)
    "encoder.read_noise_arcsec" = [0.3, 1.0, 3.0]

    [variants.one-sphere]            # optional named alternatives (an extra grid axis)
    artifacts = [ { name = "S0", center_mm = [450.0, 0.0, 0.0] } ]
    [variants.planned]               # a variant may start from a scenario of its own
    base = "../planned/paper-plan40.toml"   # (then [overrides] and its other keys apply)

    [calibrate]                      # options for every calibration
    max_iterations = 100
    fit_radius = false
    [calibrate.method_options.nga]   # per-method options
    generations = 300

    [score]
    heldout = 300                    # random workspace configurations for held-out error
    iso = true                       # ISO 10360-12-style tests on the calibrated arm

Every case has a stable id derived from its content (same file -> same ids) and a dataset key
(the scenario's content hash -- of what differs from the schema's defaults -- and seed): cases
that differ only in model or method share one simulated dataset.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.scenarios.schema import SCENARIO_DIR, Scenario

SUITE_DIR = SCENARIO_DIR / "suites"
TOP_KEYS = {"name", "description", "base", "seeds", "models", "methods", "overrides", "grid",
            "variants", "calibrate", "score"}
CALIBRATE_KEYS = {"max_iterations", "fit_radius", "loss", "loss_scale_um", "method_options",
                  "free", "fix"}
SCORE_KEYS = {"heldout", "iso", "mass_sensitivity"}
#: a suite expanding to more cases is refused unless the caller raises the limit
MAX_CASES = 100_000
MAX_SEED = 2**63 - 1
HELDOUT_RANGE = (10, 1_000_000)
LOSS_SCALE_UM_RANGE = (0.0, 1e6)  # exclusive, inclusive
#: format of the compact suite.json (format 1: every case with its full scenario; 2: compact;
#: 3: compact, with its suite_hash, result lines bound to it, files in checksums.jsonl)
MANIFEST_FORMAT = 3


def available_methods() -> list[str]:
    from armcal.calib.solvers.calibrators import METHODS

    return sorted(METHODS)


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()
                          ).hexdigest()


@dataclass(frozen=True)
class Case:
    """One calibration to run and score. Its ``scenario`` is the validated, frozen
    :class:`Scenario`: the runner hands the case to its workers as it is (pickled once per
    task), and the simulator and the scorer read its fields."""

    case_id: str
    dataset_key: str
    scenario: Scenario
    seed: int
    model: str
    method: str
    variant: str
    axes: dict  # the grid values of this case {dotted key: value}
    calibrate: dict = field(default_factory=dict)
    score: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The case as plain data (the scenario as ``Scenario.to_dict()``): format 1 of
        ``suite.json`` listed cases so."""
        return {"case_id": self.case_id, "dataset_key": self.dataset_key,
                "scenario": self.scenario.to_dict(), "seed": self.seed, "model": self.model,
                "method": self.method, "variant": self.variant, "axes": self.axes,
                "calibrate": self.calibrate, "score": self.score}

    def head(self) -> dict:
        """The identifying fields every result line starts with (:data:`CASE_FIELDS`)."""
        return {k: getattr(self, k) for k in CASE_FIELDS}


#: the per-case fields of the compact suite.json (everything else is shared)
CASE_FIELDS = ("case_id", "dataset_key", "seed", "model", "method", "variant", "axes")


@dataclass(frozen=True)
class Suite:
    """A suite expanded into cases. ``base`` (the scenario after ``overrides``),
    ``variants``, ``calibrate`` and ``score`` are what every case shares: a case's scenario
    is ``base`` (or its variant's own base, ``variant_bases``) merged with its variant's
    overrides, then with its grid values."""

    name: str
    description: str
    cases: tuple[Case, ...]
    source: str
    base: dict = field(default_factory=dict)
    variants: dict = field(default_factory=dict)
    calibrate: dict = field(default_factory=dict)
    score: dict = field(default_factory=dict)
    variant_bases: dict = field(default_factory=dict)  # variants with a scenario of their own

    def manifest(self) -> dict:
        """The compact ``suite.json``: shared content once, then one short entry per case
        (size linear in the number of cases with a small constant)."""
        return {"format": MANIFEST_FORMAT, "suite": self.name, "description": self.description,
                "source": self.source, "base_scenario": self.base, "variants": self.variants,
                "calibrate": self.calibrate, "score": self.score,
                "variant_bases": self.variant_bases,
                "cases": [{k: getattr(c, k) for k in CASE_FIELDS} for c in self.cases]}


def case_scenario(manifest: dict, entry: dict) -> Scenario:
    """The scenario of a case entry of a compact ``suite.json`` (as the runner had it)."""
    from armcal.scenarios.schema import merge, scenario_from_dict

    base = manifest.get("variant_bases", {}).get(entry["variant"], manifest["base_scenario"])
    d = merge(merge(base, manifest["variants"][entry["variant"]]), entry["axes"])
    return scenario_from_dict(d, f"suite.json case {entry['case_id']}")


def _list(d, key, kind, where, default=None):
    v = d.get(key, default)
    if v is None:
        raise ArmcalError(f"{where}: missing {key!r}")
    if not isinstance(v, list) or not v or not all(isinstance(x, kind) and
                                                    not isinstance(x, bool) for x in v):
        raise ArmcalError(f"{where}: {key}: expected a non-empty array of {kind.__name__}")
    return v


def suite_from_dict(d: dict, source: str, base_dir: Path | None = None,
                    max_cases: int | None = None) -> Suite:
    """Validate a suite's content and expand it into cases (errors name ``source`` and key).
    More than ``max_cases`` (default :data:`MAX_CASES`) cases is refused before expanding."""
    from armcal.scenarios.schema import merge

    if not isinstance(d, dict):
        raise ArmcalError(f"{source}: expected a table")
    unknown = sorted(set(d) - TOP_KEYS)
    if unknown:
        raise ArmcalError(f"{source}: unknown key(s) {', '.join(unknown)}; expected one of "
                          f"{', '.join(sorted(TOP_KEYS))}")
    name, description = _text(d, "name", Path(source).stem, source), \
        _text(d, "description", "", source)
    base_sc = _base_scenario(d, source, base_dir)
    seeds = _seeds(d, source)
    models = _models(d, source)
    methods = _names(d, "methods", ["lm"], available_methods(), source)
    overrides, grid, variants = _tables(d, source)
    cal, score = _calibrate_and_score(d, source, models, methods)
    _check_size(source, variants, grid, seeds, models, methods,
                MAX_CASES if max_cases is None else max_cases)
    base_dict = _canonical(merge(base_sc.non_default(), overrides), source)
    variants, vbases = _variant_bases(variants, overrides, source, base_dir)
    cases = _expand(base_dict, vbases, variants, grid, seeds, models, methods, cal, score,
                    source)
    _check_models_apply(cases, models, source)
    return Suite(name, description, tuple(cases), source, base_dict, variants, cal, score,
                 vbases)


def _text(d: dict, key: str, default: str, source: str) -> str:
    v = d.get(key, default)
    if not isinstance(v, str):
        raise ArmcalError(f"{source}: {key}: expected a string, got {v!r}")
    return v


def _seeds(d: dict, source: str) -> list[int]:
    seeds = _list(d, "seeds", int, source, [0])
    bad = [s for s in seeds if not 0 <= s <= MAX_SEED]
    if bad:
        raise ArmcalError(f"{source}: seeds: expected integers in [0, 2**63 - 1], got {bad[0]}")
    seen = set()
    for s in seeds:
        if s in seen:
            raise ArmcalError(f"{source}: seeds: {s} appears more than once")
        seen.add(s)
    return seeds


def _canonical_spec(spec: str) -> str:
    """A model spec in canonical form: the paper arm's, else one of an arm file's (its terms
    are checked against each case's arm when the suite expands)."""
    from armcal.calib.terms.model import canonical_spec

    try:
        return get_model(spec).name
    except ArmcalError:
        try:
            return canonical_spec(spec, general=True)[0]
        except ArmcalError:
            pass
        raise


def _models(d: dict, source: str) -> list[str]:
    """Model specs BASE[:TERM,...], recorded in canonical form."""
    try:
        names = [_canonical_spec(n) for n in _list(d, "models", str, source, ["rpy"])]
    except ArmcalError as e:
        raise ArmcalError(f"{source}: models: {e}") from None
    if len(set(names)) != len(names):
        raise ArmcalError(f"{source}: models: a model appears more than once")
    return names


def _check_size(source, variants, grid, seeds, models, methods, max_cases: int) -> None:
    n = len(variants) * len(seeds) * len(models) * len(methods)
    for vals in grid.values():
        n *= len(vals)
    if n > max_cases:
        raise ArmcalError(f"{source}: expands to {n} cases, more than the limit of "
                          f"{max_cases} (armcal suite run --max-cases N raises it)")


def _base_scenario(d: dict, source: str, base_dir: Path | None, key: str = "base"):
    """The scenario ``d[key]`` names: a built-in name or a path relative to the suite file."""
    from armcal.scenarios.schema import load_scenario

    base = d.get("base")
    if not isinstance(base, str):
        raise ArmcalError(f"{source}: {key}: expected a scenario name or path")
    base_path = Path(base)
    if base_dir is not None and not base_path.is_absolute() and (base_dir / base).exists():
        base_path = base_dir / base
    try:
        return load_scenario(base_path)
    except ArmcalError as e:
        raise ArmcalError(f"{source}: {key}: {e}") from None


def _canonical(scenario: dict, source: str) -> dict:
    """A scenario dictionary as ``suite.json`` stores it: validated, its non-default fields
    only, so that a default spelled out (or a key the schema gains later, at its default)
    changes neither the manifest nor the suite hash."""
    from armcal.scenarios.schema import scenario_from_dict

    return scenario_from_dict(scenario, source).non_default()


def _variant_bases(variants: dict, overrides: dict, source: str, base_dir: Path | None):
    """(variants without their ``base`` keys, {variant: its own base scenario with the
    suite's [overrides] applied}) -- a variant may start from a scenario of its own, e.g. a
    planned one (``base = "../planned/paper-plan40.toml"``)."""
    from armcal.scenarios.schema import merge

    plain, bases = {}, {}
    for name, vover in variants.items():
        if "base" in vover:
            sc = _base_scenario(vover, source, base_dir, f"variants.{name}.base")
            bases[name] = _canonical(merge(sc.non_default(), overrides), source)
            vover = {k: v for k, v in vover.items() if k != "base"}
        plain[name] = vover
    return plain, bases


def _model_applies(spec: str, scenario: Scenario, where: str) -> bool:
    """Whether the model ``spec`` exists for the scenario's arm (an arm file's models have the
    terms elastic / compliance (with masses) / encoderK; the paper arm's rpy+ and its
    compliance and encoder terms); a general spec on the paper arm does not apply."""
    from armcal.evaluation.scoring.arms import case_arm

    try:
        arm = case_arm(scenario)
    except ArmcalError as e:
        raise ArmcalError(f"{where}: {e}") from None
    try:
        model = get_model(spec, arm)
        if arm is not None and model.compliance and not arm.has_masses:
            return False
        return True
    except ArmcalError:
        return False


def _check_models_apply(cases: list, models: list[str], source: str) -> None:
    """Every model of the suite applies to at least one of its cases' arms."""
    used = {c.model for c in cases}
    unused = [m for m in models if m not in used]
    if unused:
        raise ArmcalError(f"{source}: models: {', '.join(unused)} applies to no arm of the "
                          "suite (an arm file's models: rpy, dh, mdh, poe with terms elastic, "
                          "compliance, encoderK; the paper arm's: rpy, rpy+, dh, mdh, poe with "
                          "compliance, encoderK)")


def _names(d: dict, key: str, default: list, known: list, source: str) -> list[str]:
    """A non-empty list of known names (models or methods)."""
    names = _list(d, key, str, source, default)
    for n in names:
        if n not in known:
            raise ArmcalError(f"{source}: {key}: unknown {key[:-1]} {n!r}; expected one of "
                              f"{', '.join(known)}")
    return names


def _tables(d: dict, source: str):
    """(overrides, grid, variants) tables, checked."""
    overrides = d.get("overrides", {})
    grid = d.get("grid", {})
    variants = d.get("variants", {"": {}})
    for key, v in (("overrides", overrides), ("grid", grid), ("variants", variants)):
        if not isinstance(v, dict):
            raise ArmcalError(f"{source}: {key}: expected a table")
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise ArmcalError(f"{source}: grid.{k}: expected a non-empty array of values")
    if not variants:
        raise ArmcalError(f"{source}: variants: expected at least one [variants.NAME] table")
    for vname, vover in variants.items():
        if not isinstance(vover, dict):
            raise ArmcalError(f"{source}: variants.{vname}: expected a table of overrides")
    return overrides, grid, variants


def _calibrate_and_score(d: dict, source: str, models: list[str], methods: list[str]):
    """The [calibrate] and [score] tables (score with its defaults), every value checked:
    types and ranges, free/fix names against every model, each method's options against
    its option dataclass (``calib.solvers.options.options_for``)."""
    cal = d.get("calibrate", {})
    if not isinstance(cal, dict):
        raise ArmcalError(f"{source}: calibrate: expected a table")
    bad = sorted(set(cal) - CALIBRATE_KEYS)
    if bad:
        raise ArmcalError(f"{source}: calibrate: unknown key(s) {', '.join(bad)}; expected "
                          f"one of {', '.join(sorted(CALIBRATE_KEYS))}")
    _check_calibrate(cal, source, models, methods)
    score = d.get("score", {})
    if not isinstance(score, dict):
        raise ArmcalError(f"{source}: score: expected a table")
    score = {"heldout": 300, "iso": True, **score}
    bad = sorted(set(score) - SCORE_KEYS)
    if bad:
        raise ArmcalError(f"{source}: score: unknown key(s) {', '.join(bad)}; expected one of "
                          f"{', '.join(sorted(SCORE_KEYS))}")
    h = score["heldout"]
    if isinstance(h, bool) or not isinstance(h, int) or \
            not HELDOUT_RANGE[0] <= h <= HELDOUT_RANGE[1]:
        raise ArmcalError(f"{source}: score.heldout: expected an integer in "
                          f"[{HELDOUT_RANGE[0]}, {HELDOUT_RANGE[1]}], got {h!r}")
    for key in ("iso", "mass_sensitivity"):
        if key in score and not isinstance(score[key], bool):
            raise ArmcalError(f"{source}: score.{key}: expected true or false, got "
                              f"{score[key]!r}")
    return cal, score


def _check_calibrate(cal: dict, source: str, models: list[str], methods: list[str]) -> None:
    from armcal.calib.kinematics.parameters import select

    where = f"{source}: calibrate"
    if "fit_radius" in cal and not isinstance(cal["fit_radius"], bool):
        raise ArmcalError(f"{where}.fit_radius: expected true or false, got "
                          f"{cal['fit_radius']!r}")
    if "loss_scale_um" in cal:
        v = cal["loss_scale_um"]
        lo, hi = LOSS_SCALE_UM_RANGE
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or not lo < v <= hi:
            raise ArmcalError(f"{where}.loss_scale_um: expected a number > {lo:g} and "
                              f"<= {hi:g}, got {v!r}")
    if "free" in cal and "fix" in cal:
        raise ArmcalError(f"{where}: give at most one of free and fix")
    for key in ("free", "fix"):
        if key in cal:
            v = cal[key]
            if not (isinstance(v, str) or (isinstance(v, list) and
                                           all(isinstance(x, str) for x in v))):
                raise ArmcalError(f"{where}.{key}: expected parameter names (a string "
                                  f"\"alpha_1,dz_*\" or an array of strings), got {v!r}")
            for m in models:
                try:
                    select(get_model(m).parameters, v)
                except ArmcalError as e:
                    raise ArmcalError(f"{where}.{key} (model {m}): {e} ({key} names the "
                                      "paper arm's parameters)") from None
    mo = cal.get("method_options", {})
    if not isinstance(mo, dict) or not all(isinstance(v, dict) for v in mo.values()):
        raise ArmcalError(f"{where}.method_options: expected a table of tables "
                          "[calibrate.method_options.METHOD]")
    extra = sorted(set(mo) - set(methods))
    if extra:
        raise ArmcalError(f"{where}.method_options: {', '.join(extra)} not in the suite's "
                          f"methods ({', '.join(methods)})")
    for method in methods:
        _check_options(method, method_options(cal, method), where)


def _check_options(method: str, options: dict, where: str) -> None:
    from armcal.calib.solvers.options import options_for

    try:
        options_for(method, **options)
    except ArmcalError as e:
        raise ArmcalError(f"{where} (method {method}): {e}") from None


def method_options(cal: dict, method: str) -> dict:
    """The options a case of ``method`` passes to the calibrator: its
    ``method_options.METHOD`` table, then the shared ``max_iterations``, ``loss`` and
    ``loss_scale_um`` (as ``f_scale`` [m]) unless that table sets them."""
    options = dict(cal.get("method_options", {}).get(method, {}))
    for k in ("max_iterations", "loss"):
        if k in cal:
            options.setdefault(k, cal[k])
    if "loss_scale_um" in cal:
        options.setdefault("f_scale", cal["loss_scale_um"] * 1e-6)
    return options


def _expand(base_dict, vbases, variants, grid, seeds, models, methods, cal, score,
            source) -> list:
    """Cases: variants (from the suite's base or their own, ``vbases``) x grid points
    (validated scenarios) x seeds x models (those that apply to the scenario's arm) x
    methods.

    One scenario validation and one content hash per grid point, one dataset key per
    (grid point, seed): the cost per case is its identity digest."""
    from armcal.scenarios.schema import merge, scenario_from_dict

    keys = list(grid)
    cases, seen = [], set()
    for vname, vover in variants.items():
        vbase = merge(vbases.get(vname, base_dict), vover)
        for combo in itertools.product(*(grid[k] for k in keys)):
            axes = dict(zip(keys, combo, strict=True))
            where = f"{source} (variant {vname!r}, {axes})" if (vname or axes) else source
            sc = scenario_from_dict(merge(vbase, axes), where)
            sc_hash = sc.content_hash()
            mine = [m for m in models if _model_applies(m, sc, where)]
            for seed in seeds:
                dkey = _digest({"scenario": sc_hash, "seed": seed})[:16]
                for model, method in itertools.product(mine, methods):
                    ident = {"variant": vname, "axes": axes, "seed": seed, "model": model,
                             "method": method}
                    cid = f"{model}-{method}-s{seed}-{_digest(ident)[:10]}"
                    if cid in seen:
                        raise ArmcalError(f"{source}: duplicate case {ident}")
                    seen.add(cid)
                    cases.append(Case(cid, dkey, sc, seed, model, method, vname, axes, cal,
                                      score))
    return cases


def load_suite(path: str | Path, max_cases: int | None = None) -> Suite:
    """Read a suite file (a bare name looks in ``scenarios/suites/``)."""
    from armcal.scenarios.schema import read_toml

    d, p = read_toml(path, SUITE_DIR, "suite")
    return suite_from_dict(d, str(path), p.parent, max_cases)
