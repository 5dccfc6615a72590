"""Shared pieces of the report's tables: grouping records, human labels, sorting, cells.

Labels: a report never shows an internal key (``compliance.enabled``, ``enabled=False``):
:func:`axis_name` and :func:`axis_value` turn a grid axis and its values into words
(:data:`AXIS_NAMES`, else the key's last part with its unit suffix as a unit).
Sorting: :func:`natural_key` orders names with numbers by the numbers' values
(``deflection-x0.25 < deflection-x1 < deflection-x4 < deflection-x100``).
"""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict

#: grid axes of the built-in suites, as the reports name them
AXIS_NAMES = {
    "compliance.enabled": "compliance",
    "compliance.stiffness_scale": "stiffness (× nominal)",
    "encoder.read_noise_arcsec": "encoder read noise [″]",
}
#: a key's unit suffix as the reports write the unit
UNITS = {"arcsec": "″", "um": "µm", "mm": "mm", "m": "m", "deg": "°", "rad": "rad",
         "n": "N", "s": "s", "ppm": "ppm"}


def axis_name(key: str) -> str:
    """A grid axis in words: ``encoder.read_noise_arcsec`` -> ``encoder read noise [″]``."""
    if key in AXIS_NAMES:
        return AXIS_NAMES[key]
    words = key.split(".")[-1].split("_")
    unit = UNITS.get(words[-1].lower()) if len(words) > 1 else None
    name = " ".join(words[:-1] if unit else words)
    return f"{name} [{unit}]" if unit else name


def axis_value(value) -> str:
    """A grid value in words: booleans as on / off, numbers as written (%g)."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, int | float):
        return f"{value:g}"
    return str(value)


def axes_label(axes: dict) -> str:
    """A grid point as the tables show it: ``compliance off``, ``encoder read noise [″] 0.3``
    (booleans as '<axis> on/off', others as '<axis> <value>'); '-' for none."""
    return ", ".join(f"{axis_name(k)} {axis_value(v)}" for k, v in axes.items()) or "-"


def condition_label(r: dict) -> str:
    """A record's variant and grid point in words ('' for neither)."""
    parts = [r.get("variant") or "", axes_label(r.get("axes") or {}) if r.get("axes") else ""]
    return ", ".join(p for p in parts if p)


def natural_key(text) -> tuple:
    """Sort key ordering the numbers inside ``text`` by value: x0.25 < x1 < x4 < x100."""
    parts = re.split(r"(\d+(?:\.\d+)?)", str(text))
    return tuple((0, float(p)) if i % 2 else (1, p) for i, p in enumerate(parts))


def json_key(key: tuple) -> tuple:
    """Sort key of a :func:`group` key (a tuple of JSON strings): natural order of each."""
    out = []
    for k in key:
        v = json.loads(k)
        out.append((0, v, "") if isinstance(v, int | float) and not isinstance(v, bool)
                   else (1, 0, natural_key(json.dumps(v, sort_keys=True))))
    return tuple(out)


def group(records, keys) -> dict:
    """Records grouped by the JSON of their ``keys`` values: {(json, ...): [record, ...]},
    in natural order of the keys (:func:`json_key`)."""
    g = defaultdict(list)
    for r in records:
        g[tuple(json.dumps(r.get(k), sort_keys=True) for k in keys)].append(r)
    return dict(sorted(g.items(), key=lambda kv: json_key(kv[0])))


def mean_sd_cell(mean, sd, fmt) -> str:
    """``mean ± sd`` in ``fmt`` (no ± for a zero or undefined sd; – for no value)."""
    if not math.isfinite(mean):
        return "–"
    s = fmt.format(mean)
    return s + (f" ± {fmt.format(sd).lstrip('+')}" if sd and math.isfinite(sd) else "")


def unconverged_label(name: str, recs) -> str:
    """A series' label; fits that did not converge (result field ``converged`` false) are
    flagged on it, so no comparison hides that one side did not converge."""
    bad = sum(r.get("converged") is False for r in recs)
    return f"{name} (⚠ {bad}/{len(recs)} not converged)" if bad else name
