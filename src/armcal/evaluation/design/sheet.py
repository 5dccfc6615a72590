"""The operator's sheet of a plan: where each artifact goes and the ordered touches.

``PLANNED.md`` (Markdown) with ``PLANNED.png`` (top and side view of the artifacts in the
arm's base frame with the probe's reach): everything a person needs to carry the plan out on
a real arm -- artifact coordinates, then every touch in order with the point on the artifact
and the posture (column reading d0, elbow and wrist branch, nominal joint angles).
"""

from __future__ import annotations

import io

import numpy as np

ELBOW = {1: "L", -1: "R"}
WRIST = {1: "+", -1: "-"}


def reach(arm) -> dict:
    """The probe centre's reach [m]: horizontal radii and heights (nominal closed form)."""
    fore = np.hypot(arm.l3, arm.offset)
    return {"r_min": max(arm.l1 - fore, 0.0), "r_max": arm.l1 + fore,
            "z_min": arm.ranges[0, 0] - arm.l3, "z_max": arm.ranges[0, 1] + arm.l3}


def picture(scenario, arm, table_z: float) -> bytes:
    """PNG: top view (x, y) and side view (horizontal distance from the column, z) [mm]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from armcal.models.artifacts import layout

    lay = layout(scenario.artifacts, scenario.probe.ball_radius_mm * 1e-3, table_z,
                 scenario.source)
    rc = reach(arm)
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5.5))
    t = np.linspace(0, 2 * np.pi, 361)
    for r, style in ((rc["r_min"], ":"), (rc["r_max"], "--")):
        top.plot(1e3 * r * np.cos(t), 1e3 * r * np.sin(t), "k", ls=style, lw=0.8)
    top.add_patch(plt.Circle((0, 0), 40, color="0.6"))
    side.add_patch(plt.Rectangle((1e3 * rc["r_min"], 1e3 * rc["z_min"]),
                                 1e3 * (rc["r_max"] - rc["r_min"]),
                                 1e3 * (rc["z_max"] - rc["z_min"]), fill=False, ls="--",
                                 lw=0.8))
    side.axhline(1e3 * table_z, color="0.4", lw=2)
    side.add_patch(plt.Rectangle((-40, 1e3 * table_z), 80, 820, color="0.6"))
    for s in lay.spheres:
        c = s.centre * 1e3
        top.add_patch(plt.Circle(c[:2], s.radius * 1e3, color="C0"))
        side.add_patch(plt.Circle((np.hypot(*c[:2]), c[2]), s.radius * 1e3, color="C0"))
        top.annotate(s.label, c[:2], xytext=(4, 4), textcoords="offset points", fontsize=8)
        side.annotate(s.label, (np.hypot(*c[:2]), c[2]), xytext=(4, 4),
                      textcoords="offset points", fontsize=8)
    for a, b, _ in lay.lengths:
        pa = next(s.centre for s in lay.spheres if s.label == a) * 1e3
        pb = next(s.centre for s in lay.spheres if s.label == b) * 1e3
        top.plot([pa[0], pb[0]], [pa[1], pb[1]], "C0", lw=2)
        side.plot([np.hypot(*pa[:2]), np.hypot(*pb[:2])], [pa[2], pb[2]], "C0", lw=2)
    for p in lay.points:
        c = p.point * 1e3
        top.plot(*c[:2], "v", color="C3", ms=9)
        side.plot(np.hypot(*c[:2]), c[2], "v", color="C3", ms=9)
        top.annotate(p.label, c[:2], xytext=(4, 4), textcoords="offset points", fontsize=8)
    lim = 1e3 * rc["r_max"] + 60
    top.set(xlabel="x [mm]", ylabel="y [mm]", title="top view (base frame; dashed: reach)",
            aspect="equal", xlim=(-lim, lim), ylim=(-lim, lim))
    side.set(xlim=(-60, lim), ylim=(1e3 * table_z - 30, 1e3 * rc["z_max"] + 60))
    side.set(xlabel="horizontal distance from the column axis [mm]", ylabel="z [mm]",
             title="side view (dashed: reach; grey: column, table)", aspect="equal")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _figures_table(figures: dict) -> list[str]:
    head = ("| plan | touches | placements | predicted error, parameters [µm] | floor "
            "(parameters, reading) [µm] | predicted held-out [µm] |")
    lines = [head, "|---|---|---|---|---|---|"]
    for name, f in figures.items():
        if f is None:
            lines.append(f"| {name} | – | – | – | – | – |")
            continue
        floor = ("–" if f.get("floor_um") is None else f"{f['floor_um']:.3f} "
                 f"({f['floor_param_um']:.3f}, {f['floor_reading_um']:.3f})")
        lines.append(f"| {name} | {f['n_touches']} | {f.get('placements', '–')} | "
                     f"{f['criterion_um']:.3f} | {floor} | {f['heldout_um']:.3f} |")
    return lines


def _artifact_rows(scenario) -> list[str]:
    lines = ["| # | artifact | type | centre x, y, z [mm] | orientation | touches |",
             "|---|---|---|---|---|---|"]
    for k, a in enumerate(scenario.artifacts, 1):
        c = ", ".join(f"{v:.1f}" for v in a.center_mm)
        if a.type == "ball_bar":
            o = f"bar {a.length_mm:.1f} mm along ({', '.join(f'{v:.3f}' for v in a.direction)})"
        elif a.type == "cone":
            o = f"seat axis ({', '.join(f'{v:.3f}' for v in a.pole)})"
        elif a.type == "ball_plate":
            o = f"{a.rows} x {a.cols} plate, pitch {a.pitch_mm:.1f} mm, top face at centre"
        else:
            o = f"sphere radius {a.radius_mm:.3f} mm, stem down to the table"
        lines.append(f"| {k} | {a.name} | {a.type} | {c} | {o} | {len(a.touches)} |")
    return lines


def _touch_rows(scenario, tasks, configs) -> list[str]:
    lines = ["| # | label | point on the sphere (unit direction x, y, z) | polar / azimuth "
             "[deg] | d0 [mm] | elbow | wrist | θ1, θ2, θ3 [deg] |",
             "|---|---|---|---|---|---|---|---|"]
    for t, q in zip(tasks, configs, strict=True):
        n = t.normal
        if t.kind == "point":
            where, ang = "seat (ball in the cone)", "–"
        else:
            where = ", ".join(f"{v:+.3f}" for v in n)
            ang = f"{np.degrees(np.arccos(np.clip(n[2], -1, 1))):.0f} / " \
                  f"{np.degrees(np.arctan2(n[1], n[0])):.0f}"
        th = ", ".join(f"{np.degrees(v):.1f}" for v in q[1:])
        p = t.posture
        lines.append(f"| {t.index + 1} | {t.label} | {where} | {ang} | {p.d0 * 1e3:.1f} | "
                     f"{ELBOW[p.elbow]} | {WRIST[p.wrist]} | {th} |")
    return lines


def sheet(scenario, figures: dict, record: dict, command: str, png_name: str,
          pictures: tuple = ()) -> str:
    """The Markdown text of the operator's sheet of a planned scenario; ``pictures``:
    (title, file name, caption) of further pictures (rendered scene, identifiability)."""
    from armcal.sim import build_world, touch_tasks
    from armcal.sim.probing import explicit_candidate

    world = build_world(scenario)
    tasks = touch_tasks(world)
    pl = scenario.planner
    search = dict(n_heights=1, clearance=pl.clearance_mm * 1e-3, stylus_clearance=0.2e-3,
                  column_margin=pl.column_margin_mm * 1e-3,
                  joint_margin=np.radians(pl.joint_margin_deg))
    arm = world.nominal_arm()
    configs = [explicit_candidate((arm, t.target, t.normal, world.layout.obstacles),
                                  t.posture, {**search, "max_shank": t.max_shank}, "sheet")[0]
               for t in tasks]
    out = [f"# Calibration plan: {scenario.name}", "", scenario.description, "",
           f"Made by `{command}`.", "",
           "## Predicted figures", "",
           "From nominal information only (no simulation): *predicted error, parameters* is "
           "the design criterion (RMS aligned workspace error due to the parameter estimate; "
           "directions a plan leaves unidentified count at the nominal arm's tolerance); "
           "*floor* is the suites' floor of this plan (the same function: the unweighted fit, "
           "the readings' noise through it, at the suites' workspace sampler; "
           "docs/calibration.md) with its parameter and reading terms; *predicted held-out* "
           "adds the held-out readings' own read noise and quantisation (the floor's reading "
           "term) to the predicted error.",
           ""]
    out += _figures_table(figures)
    out += ["", f"Candidate set: {record['candidate_touches']} candidate touches over "
            f"{sum(record['candidate_poses'].values())} candidate poses "
            f"({', '.join(f'{k}: {v}' for k, v in record['candidate_poses'].items())}); "
            f"criterion {record['criterion'].upper()}-optimal; {record['swaps']} touch swaps, "
            f"{record['placement_moves']} placement moves; {record['seconds']:.1f} s."
            + (f" On its placements no {record['n_touches']}-touch plan can predict less than "
               f"{record['approximate_bound_um']:.3f} µm (approximate I-optimal design, "
               f"Frank–Wolfe: {record['approximate_optimum_um']:.3f} µm)."
               if "approximate_bound_um" in record else ""), "",
            "## Where the artifacts go", "",
            "Base frame of the arm: origin on the column axis at d0 = 0, z up along the column, "
            "x towards link 1 at θ1 = 0. Sphere centres (ball bar: its mid-point; cone: the "
            "probe-ball centre when seated).", "", f"![layout]({png_name})", ""]
    out += _artifact_rows(scenario)
    names = {a.name for a in scenario.artifacts}
    moved = sorted({n.rpartition("-")[0] for n in names if n.rpartition("-")[0] in names})
    if moved:
        out += ["", f"{', '.join(moved)}: one artifact moved between placements (`NAME`, "
                "`NAME-2`, ...), probed one placement at a time; the plan keeps each "
                "placement's touches clear of all the others as well."]
    out += ["", "## Touches, in order", "",
            "Move the column to d0, take the elbow side (L: seen from above the forearm turns "
            "counter-clockwise from link 1; R: clockwise) and the wrist sign (sign of θ3), and "
            "touch the sphere at the given outward direction (polar angle from +z, azimuth "
            "from +x). The joint angles are those of the nominal arm.", ""]
    out += _touch_rows(scenario, tasks, configs)
    for title, name, caption in pictures:
        out += ["", f"## {title}", "", f"![{title}]({name})", "", caption]
    return "\n".join(out) + "\n"
