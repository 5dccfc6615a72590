"""The certificate as one HTML page: self-contained (inline style, no images, no scripts,
no external references), so it opens offline and prints on one sheet."""

from __future__ import annotations

from html import escape

from .decision import NO_SPEC
from .spec import FIGURES

STYLE = """body{font-family:sans-serif;max-width:60em;margin:1em auto;color:#111}
h1{font-size:1.5em;margin-bottom:0}h2{font-size:1.1em;border-bottom:1px solid #999}
table{border-collapse:collapse;margin:.4em 0}td,th{border:1px solid #bbb;padding:.2em .5em;
text-align:left;vertical-align:top}.warn{border:3px solid #b00;color:#b00;padding:.5em;
font-weight:bold}.ok{color:#060}.bad{color:#b00;font-weight:bold}.sign td{height:2.5em;
min-width:14em}small{color:#444}"""


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _table(rows, head=None) -> str:
    out = ["<table>"]
    if head:
        out.append("<tr>" + "".join(f"<th>{escape(h)}</th>" for h in head) + "</tr>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{escape(_fmt(c))}</td>" for c in r) + "</tr>")
    return "\n".join(out + ["</table>"])


def _section(title: str, body: str) -> str:
    return f"<h2>{escape(title)}</h2>\n{body}"


def _arm_data_model(c: dict) -> str:
    a, d, m, cal = c["arm"], c["data"], c["model"], c["calibration"]
    rows = [("arm", a.get("name")), ("arm source", a.get("source")),
            ("arm sha256", a.get("sha256")), ("joints", ", ".join(a["joints"])),
            ("calibration file", cal["file"]), ("calibration sha256", cal["sha256"]),
            ("touch data", d["input"]), ("touch data sha256", d["input_sha256"]),
            ("touches", d["n_touches"]),
            ("artifacts", ", ".join(f"{x['label']} ({x['kind']})" for x in d["artifacts"])),
            ("model", f"{m['name']}: {m['n_parameters']} parameters, {m['n_free']} free"),
            ("error terms", ", ".join(m["terms"]) or "none")]
    return _table([r for r in rows if r[1] is not None])


def _fit(c: dict) -> str:
    f = c["fit"]
    cls = "ok" if f["converged"] else "bad"
    verdict = "converged" if f["converged"] else "NOT CONVERGED"
    rows = [("method", f["method"]), ("residual RMS f [um]", f["rms_um"]),
            ("iterations", f["iterations"]), ("stop", f["message"]),
            ("rank / unknowns", f"{f['rank']} / {f['n_unknowns']}")]
    return f'<p class="{cls}">Fit status: {escape(verdict)} ({escape(str(f["status"]))})</p>' \
        + _table(rows)


def _identifiability(c: dict) -> str:
    ident, frame = c["identifiability"] or {}, c["frame"] or {}
    parts = [f"<p>{escape(frame.get('definition', ''))}. Tips are defined up to "
             f"{escape(str(frame.get('defined_up_to', '-')))}; fixed by "
             f"{escape(str(frame.get('fixed_by', '-')))}. Directions held at nominal: "
             f"{escape(str(frame.get('held_at_nominal', '-')))}.</p>"]
    combos = ident.get("combinations")
    if combos:
        from armcal.calib.analysis.combinations import Combination

        rows = [(Combination(x["name"], x["terms"], x["value"], x["sigma"], x["unit"])
                 .expression(), x["value"], x["sigma"], x["unit"]) for x in combos]
        parts.append("<p>What the data determine: the identifiable combinations of the "
                     "parameters (a parameter's own standard deviation means nothing where "
                     "it is not identifiable).</p>")
        parts.append(_table(rows, ("combination", "value", "sigma", "unit")))
    elif ident.get("combinations_note"):
        parts.append(f"<p>{escape(ident['combinations_note'])}</p>")
    parts.append(f"<p>Rank {escape(str(ident.get('rank')))} of "
                 f"{escape(str(ident.get('n_unknowns')))} unknowns.</p>")
    return "\n".join(parts)


def _points(c: dict) -> str:
    pu = c["point_uncertainty_um"]
    rn = pu.get("reading_noise", {})
    rows = [("RMS [um]", pu["rms"]), ("p95 [um]", pu["p95"]),
            ("from the calibration (its covariance), RMS [um]", pu.get("parameters_rms")),
            ("from one reading's noise, RMS [um]", pu.get("reading_rms")),
            ("reading noise", f"{rn.get('source')}: " + ", ".join(
                f"{_fmt(rn[k])} {u}" for k, u in (("revolute_arcsec", "arcsec revolute"),
                                                  ("prismatic_um", "um prismatic"))
                if rn.get(k) is not None)),
            ("over", f"{pu.get('points')} configurations of the workspace "
                     "(uniform inside the joint ranges, seed 0)"),
            ("frame", pu.get("frame"))]
    return ("<p>The predicted 3D error of a measured point over the arm's workspace: 95 % of "
            "points measured with this calibration are predicted to be within p95.</p>"
            + _table(rows))


def _iso(c: dict) -> str:
    iso = c["iso"]
    if iso is None:
        return "<p>No ISO test data given (<code>--iso</code>).</p>"
    rows = [(FIGURES.get(k, k), v["value_um"], v["U_um"]) for k, v in iso["figures"].items()]
    skipped = "".join(f"<li>{escape(s['label'])}: {escape(s['why'])}</li>"
                      for s in iso.get("skipped", []))
    return (_table(rows, ("figure", "value [um]", f"U (k = {_fmt(iso['k'])}) [um]")) +
            f"<p><small>{escape(iso['method'])}.</small></p>" +
            (f"<p>Not evaluated:</p><ul>{skipped}</ul>" if skipped else ""))


def _decision(c: dict) -> str:
    d = c["decision"]
    if d == NO_SPEC:
        return f"<p>{escape(NO_SPEC)}: no conformance decision.</p>"
    rows = [(FIGURES.get(k, k), r["value_um"], r["U_um"], r["mpe_um"],
             r["acceptance_limit_um"], r["result"]) for k, r in d["figures"].items()]
    cls = "ok" if d["overall"] == "conforms" else "bad"
    return (f'<p class="{cls}">Decision against {escape(d["specification"])}: '
            f'{escape(d["overall"])}</p>' + (f'<p class="bad">{escape(d["note"])}</p>'
                                              if d.get("note") else "") +
            _table(rows, ("figure", "E [um]", "U = guard band [um]", "MPE [um]",
                          "acceptance limit MPE - U [um]", "result")) +
            f"<p><small>Decision rule: {escape(d['rule'])}.</small></p>")


def render_certificate(c: dict) -> str:
    """The HTML page of certificate ``c`` (:func:`build_certificate`)."""
    warn = "".join(f'<p class="warn">{escape(w)}</p>' for w in c["warnings"])
    body = [f"<h1>Calibration certificate</h1>\n<p><small>armcal {escape(c['armcal_version'])}"
            f", {escape(c['created'])}</small></p>", warn,
            _section("Arm, data and model", _arm_data_model(c)),
            _section("Fit and convergence", _fit(c)),
            _section("Frame and identifiability", _identifiability(c)),
            _section("Predicted point uncertainty over the workspace", _points(c)),
            _section("ISO 10360-12 / ASME B89.4.22 figures", _iso(c)),
            _section("Conformance (ISO 14253-1)", _decision(c)),
            _section("Signatures", '<table class="sign"><tr><th>calibrated by</th><td></td>'
                     "<th>date</th><td></td></tr><tr><th>checked by</th><td></td><th>date"
                     "</th><td></td></tr></table>")]
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>Calibration certificate: {escape(c['calibration']['file'])}</title>\n"
            f"<style>{STYLE}</style>\n</head>\n<body>\n" + "\n".join(body) +
            "\n</body>\n</html>\n")
