"""Conformance decisions per ISO 14253-1 (decision rules for verifying conformity).

Every figure here is one-sided: a magnitude that must not exceed its MPE. With the measured
value E, its expanded uncertainty U (coverage factor k, the certificate's figures) and the
MPE, the default rule of ISO 14253-1 for *proving conformance* applies a guard band of U
inside the specification:

- ``conforms``: E <= MPE - U (the acceptance zone is [0, MPE - U]);
- ``does not conform``: E > MPE + U (non-conformance proven: the rejection zone starts at
  MPE + U);
- ``not proven``: in between (the uncertainty range straddles the MPE: neither conformance
  nor non-conformance is proven).

A predicted figure with no measurement (the point uncertainty's p95) is compared with its
MPE directly (U = 0: it is itself an uncertainty). A specified figure without data is
``not measured``. The overall decision: ``does not conform`` if any figure does not;
``conforms`` if every specified figure conforms; else ``conformance not proven``.
"""

from __future__ import annotations

RULE = ("ISO 14253-1 default rule for proving conformance: a figure conforms when its "
        "measured value E <= MPE - U (guard band U inside the specification: acceptance zone "
        "[0, MPE - U]); it does not conform when E > MPE + U; in between neither is proven")
NO_SPEC = "no specification given"


def decide_one(value: float | None, U: float | None, mpe: float) -> dict:
    """The decision on one figure (module docstring): value, U, MPE [um] -> its record."""
    if value is None:
        return {"mpe_um": mpe, "value_um": None, "U_um": None, "acceptance_limit_um": None,
                "result": "not measured"}
    E, u = abs(float(value)), float(U or 0.0)
    limit = mpe - u
    result = ("conforms" if E <= limit else "does not conform" if E > mpe + u
              else "not proven")
    return {"mpe_um": mpe, "value_um": E, "U_um": u, "acceptance_limit_um": limit,
            "guard_band_um": u, "result": result}


def decide(figures: dict, spec) -> dict | str:
    """{"rule", "specification", "coverage_factor", "figures": {name: record}, "overall"} for
    ``figures`` {name: (value [um] | None, U [um] | None)} against ``spec`` (None: the string
    :data:`NO_SPEC`)."""
    if spec is None:
        return NO_SPEC
    recs = {name: decide_one(*figures.get(name, (None, None)), mpe)
            for name, mpe in spec.mpe_um.items()}
    results = [r["result"] for r in recs.values()]
    overall = ("does not conform" if "does not conform" in results else
               "conforms" if all(r == "conforms" for r in results) else
               "conformance not proven")
    return {"rule": RULE, "specification": spec.name or spec.source,
            "coverage_factor": spec.k, "figures": recs, "overall": overall}
