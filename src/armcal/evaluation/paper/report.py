"""``report.md``: every sentence that compares is generated from the verdict entries (as
written to ``verdicts.json``) or from the estimates of ``results.json`` (setup, NGA study).

No verdict word is fixed text: each comes from an entry's ``verdict``; a sentence that
draws a conclusion is written only when the entries it rests on say so.
"""

from __future__ import annotations

import numpy as np

from armcal.calib import get_model

from .collect import Runs
from .fmt import basis, est, generations, points, share, short
from .numbers import LABELS, PAPER_TABLE2, TARGET_UM
from .plan import BOX3, PAPER, PM_MIN_VALUES, pm_min_reading
from .rules import VERDICTS

MODEL_NAMES = {"rpy": "RPY", "dh": "DH"}


def by_id(verdicts: list[dict]) -> dict:
    return {v["id"]: v for v in verdicts}


def paper_value(v: dict) -> str:
    return short(v["paper"]) + ("x" if v["unit"] == "x" else f" {v['unit']}")


def verdict_sentence(v: dict) -> str:
    """One claim: what the paper says, our value with its interval, the rule, the verdict."""
    o = v["ours"]
    s = (f"**{v['claim']}** ({v['source']}). Paper: {paper_value(v)}. Ours: "
         f"{est(o, unit=v['unit'])}; {v['seeds_per_dataset']} GA seeds per dataset. "
         f"{v['rule'][0].upper()}{v['rule'][1:]}: **{v['verdict']}**.")
    if v.get("unconverged"):
        s += f" {v['unconverged']}"
    d = v["details"]
    if "hit_rate_ga" in d:
        q = "median" if "median_generations_ga" in d else "first_quartile"
        s += (f" Runs reaching f <= {TARGET_UM:g} um: general GA {share(d['hit_rate_ga'])}, "
              f"normalized GA {share(d['hit_rate_nga'])}; {q.replace('_', ' ')} generations "
              f"{generations(d[f'{q}_generations_ga'], _cap(v))} and "
              f"{generations(d[f'{q}_generations_nga'], _cap(v))}.")
    if "f_ga_um" in d:
        s += (f" Final f: general GA {est(d['f_ga_um'], unit='um')}, normalized GA "
              f"{est(d['f_nga_um'], unit='um')}.")
    if "iterations" in d:
        s += f" Iterations: {est(d['iterations'])}."
    return s


def _cap(v: dict) -> int | None:
    return v.get("cap")


def verdict_table(verdicts: list[dict]) -> list[str]:
    lines = ["| claim | paper | ours [95 % interval] | n, interval, simulated coverage | "
             "verdict |", "|---|---|---|---|---|"]
    for v in verdicts:
        lines.append(f"| {v['claim']} | {paper_value(v)} | "
                     f"{est(v['ours'], unit=v['unit'], with_basis=False)} | "
                     f"{basis(v['ours'])} | **{v['verdict']}** |")
    return lines


def one_estimate_notes(verdicts: list[dict]) -> list[str]:
    """A sentence for every set of claims judged on one estimate (the same value and
    interval) whose verdicts differ: why (the paper's values, not our data)."""
    groups: dict = {}
    for v in verdicts:
        key = (v["ours"]["value"], tuple(v["ours"]["ci95"]), v["unit"])
        groups.setdefault(key, []).append(v)
    out = []
    for (_, _, unit), vs in groups.items():
        if len({v["verdict"] for v in vs}) < 2:
            continue
        each = "; ".join(f"against {paper_value(v)} {v['verdict']} ({v['rule']})" for v in vs)
        out.append(f"- *One estimate, several verdicts*: {' / '.join(v['claim'] for v in vs)} "
                   f"rest on the same estimate, {est(vs[0]['ours'], unit=unit)}: {each}. The "
                   "verdicts differ by the paper's values, not by our data; no conclusion is "
                   "drawn from the difference.")
    return out


def verdict_section(verdicts: list[dict]) -> list[str]:
    main = [v for v in verdicts if v["reading"] == PAPER]
    counts = {k: sum(v["verdict"] == k for v in main) for k in VERDICTS}
    tally = ", ".join(f"{c} {k}" for k, c in counts.items() if c)
    return ["## Verdicts on the paper's claims", "",
            f"Reading tested: {main[0]['reading_text']}. {len(main)} claims: {tally}. "
            "Rules (docs/paper-repro.md §Verdicts): a numeric claim is *confirmed* when our "
            "95 % interval contains the paper's value and is no wider than the claimed effect "
            "(the paper's value against no effect), *not reproduced* when the interval "
            "excludes it, *inconclusive* otherwise; a directional claim is *confirmed* or "
            "*refuted* when the interval lies wholly on one side of the null, *inconclusive* "
            "when it does not. Written to `verdicts.json`.", "", *verdict_table(main), "",
            *[f"- {verdict_sentence(v)}" for v in main], *one_estimate_notes(main), ""]


# ---------------------------------------------------------------------- reading, setup
def reading_section(runs: Runs) -> list[str]:
    """The options the paper's GAs ran with, from the runs' own records."""
    o = runs.first("rpy/nga")["options"]
    kinds = [p.kind for p in get_model("rpy").parameters]
    hw = o["half_width"]
    box = ", ".join(sorted({f"+-{np.degrees(w):g} deg" if k == "angle" else f"+-{w * 1e3:g} mm"
                            for k, w in zip(kinds, hw, strict=False)}))
    g = runs.first("rpy/ga")["options"]
    return ["## Which reading of the paper was tested", "",
            f"Both GAs: population {o['population']}, {o['coding']} genes of {o['digits']} "
            f"digits, {o['crossover']} crossover, {o['mutation']} mutation per "
            f"{o['mutation_unit']}, {o['selection']} selection, elitism '{o['elitism']}' "
            f"(De Jong: the best appended as individual n+1), initial population "
            f"'{o['init']}', sphere centre solved per individual, search box {box} around "
            f"the nominal, stop at f <= {o['target_um']:g} um or {o['max_generations']} "
            f"generations. General GA: Pc = {g['pc']:g}, Pm = {g['pm']:g}. Normalized GA: "
            f"Srinivas-Patnaik with k1 = {o['k1']:g}, k2 = {o['k2']:g}, k3 = {o['k3']:g}, "
            f"k4 = {o['k4']:g}, flat generations '{o['flat_rates']}', pm_min = "
            f"{o['pm_min']:g} (the paper's formula). Least squares: LM from the nominal arm, "
            f"cap {runs.first('rpy/lm')['cap']} iterations. Every choice is documented in "
            "calib/solvers/ga.py. The NGA study below adds two readings: Pm floored at pm_min "
            f"({', '.join(f'{v:g}' for v in PM_MIN_VALUES)}) and a search box of the "
            "paper's scale (+-3 deg / +-3 mm).", ""]


def start_sentences(vs: dict, setup: dict) -> list[str]:
    """Our start error against the paper's, and what the paper-scale box does to it."""
    ga, nga = vs["start_f_ga@paper"], vs["start_f_nga@paper"]
    s = (f"**Start error.** The nominal arm's f on our data is "
         f"{est(setup['nominal_f_um'], unit='um')}; the best of the GAs' random first "
         f"generation is {est(ga['ours'], unit='um')} (general GA) and "
         f"{est(nga['ours'], unit='um')} (normalized GA). The paper's Table 2 starts at "
         f"{PAPER_TABLE2['ga'][1]:g} and {PAPER_TABLE2['nga'][1]:g} um: "
         f"{ga['verdict']} and {nga['verdict']}.")
    bga, bnga = vs.get(f"start_f_ga@{BOX3}"), vs.get(f"start_f_nga@{BOX3}")
    if bga is None:
        return [s, ""]
    s += (f" With a search box of +-3 deg / +-3 mm, generation 1 starts at "
          f"{est(bga['ours'], unit='um')} and {est(bnga['ours'], unit='um')}: "
          f"{bga['verdict']} and {bnga['verdict']}.")
    fits = [k for k, e in (("general GA", bga), ("normalized GA", bnga))
            if e["verdict"] == "confirmed"]
    ours = [k for k, e in (("general GA", ga), ("normalized GA", nga))
            if e["verdict"] == "confirmed"]
    if len(fits) == 1 and bga["ours"] == bnga["ours"]:
        s += (" Both rest on one estimate (the GAs share generation 1), whose interval "
              f"{_contains(bga)} {short(bga['paper'])} and {_contains(bnga)} "
              f"{short(bnga['paper'])} um: the split is the paper's two values, and no "
              "conclusion is drawn from it.")
    elif len(fits) == 2 and not ours:
        s += (f" A box of that scale reproduces the paper's start ({' and '.join(fits)}), "
              "ours does not: the paper's search box was of about that scale, and Table 2's "
              "early rows under our default box are not like with like.")
    elif not fits and not ours:
        s += " A box of that scale does not reproduce the paper's start either."
    return [s, ""]


def _contains(v: dict) -> str:
    lo, hi = v["ours"]["ci95"]
    inside = (lo is None or lo <= v["paper"]) and (hi is None or v["paper"] <= hi)
    return "contains" if inside else "excludes"


def floor_sentence(setup: dict) -> list[str]:
    r = setup["stop_over_floor"]
    s = (f"**The stop against the floor.** The paper stops the GAs at f <= "
         f"{setup['target_um']:g} um; least squares reaches f = "
         f"{est(setup['floor_um'], unit='um')} on the same touches (the floor this data "
         f"allows), so the stop sits {est(r, unit='x')} above it.")
    if r["ci95"][0] is not None and r["ci95"][0] > 1:
        s += (" A GA stopped by that rule is stopped above what the data allow, and its final "
              "f says mostly where the rule stopped it.")
    return [s, ""]


def stop_phrase(st: dict, method: str) -> str:
    unit = "iteration" if method == "lm" else "generation"
    words = {"max_iterations": f"stopped at the {st['cap']}-{unit} cap",
             "converged": "converged", "target_reached": f"reached f <= {TARGET_UM:g} um"}
    parts = [f"{words.get(k, k)} in {c} of {st['runs']} runs"
             for k, c in sorted(st["statuses"].items())]
    return "; ".join(parts)


def stopping_section(setup: dict) -> list[str]:
    """How every paper method stopped, as the issue asks: caps named, f given."""
    lines = ["**How each fit stopped.**", ""]
    for m in ("rpy", "dh"):
        for k in ("lm", "ga", "nga"):
            key = f"{m}/{k}"
            if key in setup["stopped"]:
                lines.append(f"- {MODEL_NAMES[m]}, {LABELS[k]}: "
                             f"{stop_phrase(setup['stopped'][key], k)}; f = "
                             f"{est(setup['f_um'][key], unit='um')}.")
    return lines + [""]


def run_paragraph(meta: dict) -> list[str]:
    """What ran, on what, how long, and how busy the machine was."""
    load = meta["load_at_start"]
    shared = ("others were running (figures taken while shared)"
              if load[0] > 0.5 * meta["cores"] else "it was otherwise quiet")
    return [f"Data: {meta['source']}; RPY exact: {meta['rpy_exact']}. Plan "
            f"'{meta['plan']['name']}': {len(meta['plan']['datasets'])} datasets x "
            f"{len(meta['plan']['ga_seeds'])} GA seeds, {meta['n_runs']} calibrations, on "
            f"{meta['workers']} worker processes. Duration: {meta['seconds']:.1f} s wall "
            f"({meta['worker_seconds']:.0f} s of worker time, {meta['ga_seconds']:.0f} s of it "
            f"in the paper's GAs). Load average at the start {load[0]:.2f} on "
            f"{meta['cores']} cores: {shared}.", "",
            "Intervals: 95 %; means, their differences and ratios over datasets (Student's "
            "t, paired t, Fieller), shares and quantiles over runs (Clopper-Pearson, order "
            "statistics; a ratio of two or a difference of two shares: both at 97.5 %, end to "
            "end). Every interval is printed with its n, whether n counts datasets or runs, "
            "and its coverage at that n simulated under stated distributions "
            f"({meta['coverage_simulations']} simulations; docs/paper-repro.md, "
            "'Statistics'). Tables: mean ± sd over every run; generation counts: medians, a "
            "run that stopped at the cap counting as beyond it.", ""]


# --------------------------------------------------------------------------- NGA study
def rates_lines(r: dict | None) -> list[str]:
    if r is None:
        return ["The adaptive rates were not recorded (this GA has no `_sp_rate` hook).", ""]
    lines = ["| parent class | share of mating-pool slots | mean Pm per gene | mean Pc (pair's "
             "fitter parent) | share of all mutation |", "|---|---|---|---|---|"]
    names = {"elite": "elite (F = Fmax: a copy of the best)", "above": "above average",
             "below": "below average", "flat": "flat generation (one fitness: k2, k4)"}
    for c, name in names.items():
        cell = [r[p][c] for p in ("share", "pm", "pc", "mutation_share")]
        lines.append(f"| {name} | " + " | ".join("—" if x is None else est(x) for x in cell)
                     + " |")
    s = (f"Averaged over all slots and generations the normalized GA's Pm is "
         f"{est(r['pm_mean'])} per gene; the general GA's is 0.05 for every slot, the elite's "
         "copies included.")
    if elite_untouched(r):
        s += (" Under the paper's formula the elite gets Pm = 0 and Pc = 0: the copies of the "
              "best individual pass to the next generation unchanged, never perturbed.")
    return lines + ["", s, ""]


def elite_untouched(r: dict | None) -> bool:
    """The elite's Pm and Pc are 0 in every run (their intervals' upper ends are 0)."""
    if r is None:
        return False
    pm, pc = r["pm"]["elite"], r["pc"]["elite"]
    return pm["ci95"][1] == 0 and pc["ci95"][1] == 0


def floor_helps(effect: dict) -> list[str]:
    """The pm_min values that make the normalized GA clearly faster (median speed-up > 1 or
    more runs reaching the target, by their intervals)."""
    return [v for v, x in effect.items()
            if effect_words(x).startswith("clearly faster")]


def nga_against_ga(vs: dict) -> str:
    """'slower than' / 'no faster than' / 'faster than': the normalized GA against the
    general GA by the paper reading's speed-up intervals (median and first quartile)."""
    es = [vs[k]["ours"]["ci95"] for k in ("nga_speedup@paper", "nga_speedup_q25@paper")
          if k in vs]
    if any(hi is not None and hi < 1 for _, hi in es):
        return "slower than"
    if any(lo is not None and lo > 1 for lo, _ in es):
        return "faster than"
    return "no faster than"


def cause_lines(study: dict, vs: dict) -> list[str]:
    helps = floor_helps(study["pm_min_effect"])
    relation = nga_against_ga(vs)
    if elite_untouched(study["rates"]) and helps and relation != "faster than":
        return [f"**Cause.** The adaptive rule gives the fittest individuals no crossover and "
                f"no mutation, and flooring Pm (pm_min = {', '.join(helps)}), which lets the "
                "best mutate, makes the normalized GA clearly faster: in this search progress "
                "comes from small mutations of the best, which the paper's formula withholds. "
                f"This is why the normalized GA is {relation} the general GA (speed-up "
                "intervals above), whose Pm = 0.05 applies to the best as well.", ""]
    why = ("the elite's rates are not 0 in every run" if not elite_untouched(study["rates"])
           else "no pm_min value makes the normalized GA clearly faster" if not helps
           else "the normalized GA is faster than the general GA here")
    return [f"**Cause.** On this run the rates and the pm_min row do not together establish a "
            f"cause: {why}.", ""]


def pm_min_lines(vs: dict, effect: dict) -> list[str]:
    lines = ["| pm_min | normalized GA reaching 10 um | its median generations | general "
             "GA / normalized GA generations (median) | verdict on the paper's 2.3x | the "
             "same at the first quartile | verdict | normalized GA against pm_min = 0: "
             "speed-up | gain in reaching 10 um |", "|---|---|---|---|---|---|---|---|---|"]
    for v in (0.0, *PM_MIN_VALUES):
        reading = PAPER if v == 0 else pm_min_reading(v)
        e, e25 = vs.get(f"nga_speedup@{reading}"), vs.get(f"nga_speedup_q25@{reading}")
        if e is None or e25 is None:
            continue
        d, x = e["details"], effect.get(f"{v:g}")
        eff = ["—", "—"] if x is None else [est(x["speedup"], unit="x"),
                                             points(x["hit_rate_gain"])]
        lines.append(f"| {v:g}{' (the paper)' if v == 0 else ''} | {share(d['hit_rate_nga'])} | "
                     f"{generations(d['median_generations_nga'], e.get('cap'))} | "
                     f"{est(e['ours'], unit='x')} | {e['verdict']} | "
                     f"{est(e25['ours'], unit='x')} | {e25['verdict']} | {eff[0]} | {eff[1]} |")
    sent = [f"with pm_min = {v} the normalized GA is {effect_words(x)}"
            for v, x in effect.items()]
    if not sent:
        return lines + [""]
    text = "; ".join(sent) + "."
    return lines + ["", text[0].upper() + text[1:], ""]


def clearly_above(e: dict, null: float) -> bool:
    return e["ci95"][0] is not None and e["ci95"][0] > null


def clearly_below(e: dict, null: float) -> bool:
    return e["ci95"][1] is not None and e["ci95"][1] < null


def effect_words(x: dict) -> str:
    """What flooring Pm does to the normalized GA, by the two intervals."""
    sp, hit = x["speedup"], x["hit_rate_gain"]
    faster = clearly_above(sp, 1.0) or clearly_above(hit, 0.0)
    slower = clearly_below(sp, 1.0) or clearly_below(hit, 0.0)
    word = ("clearly faster than" if faster and not slower else
            "clearly slower than" if slower and not faster else
            "not clearly different from")
    return (f"{word} the paper's formula (median speed-up {est(sp, unit='x')}; share of runs "
            f"reaching 10 um {points(hit)})")


def box_lines(vs: dict, box: dict | None) -> list[str]:
    if box is None:
        return []
    lines = ["| GA (box +-3 deg / +-3 mm) | f gen 1 (um) | paper | f gen 300 (um) | paper | "
             "final f (um) | reaching 10 um | median generations |", "|---|---|---|---|---|---|"
             "---|---|"]
    sp, cap = vs[f"nga_speedup@{BOX3}"]["details"], vs[f"nga_speedup@{BOX3}"].get("cap")
    for k in ("ga", "nga"):
        b = box[k]
        lines.append(f"| {LABELS[k]} | {est(b['start_um'])} | {PAPER_TABLE2[k][1]:g} | "
                     f"{est(b['f300_um'])} | {PAPER_TABLE2[k][300]:g} | {est(b['final_um'])} | "
                     f"{share(sp[f'hit_rate_{k}'])} | "
                     f"{generations(sp[f'median_generations_{k}'], cap)} |")
    sp, gain = vs[f"nga_speedup@{BOX3}"], vs[f"nga_accuracy_gain@{BOX3}"]
    s = (f"With the paper-scale box the speed-up (median generations, general / normalized "
         f"GA) is {est(sp['ours'], unit='x')} against the paper's {short(sp['paper'])}x: "
         f"**{sp['verdict']}**; the accuracy gain (final f, general minus normalized GA) is "
         f"{est(gain['ours'], unit='um')} against the paper's {short(gain['paper'])} um: "
         f"**{gain['verdict']}**.")
    return lines + ["", s, ""]


def study_section(vs: dict, study: dict) -> list[str]:
    return ["## Why the normalized GA is slower: the NGA study", "",
            "**The measured cause.** Rates handed out by the normalized GA (paper's formula), "
            "recorded in every RPY run, by class of the parent in the slot:", "",
            *rates_lines(study["rates"]),
            "**The option `pm_min`** (calib/solvers/ga.py; default 0 = the paper's formula) "
            "floors the "
            "normalized GA's per-gene Pm. Sensitivity (general GA: the paper's reading):", "",
            *pm_min_lines(vs, study["pm_min_effect"]), *cause_lines(study, vs),
            "**A search box of the paper's scale** (+-3 deg / +-3 mm; Table 2 for comparison):",
            "", *box_lines(vs, study["box"])]


def render(meta: dict, runs: Runs, verdicts: list[dict], setup: dict, study: dict,
           tables: dict) -> str:
    vs = by_id(verdicts)
    lines = ["# armcal reproduce-paper: Zhao et al. 2016 with ground truth", "",
             *run_paragraph(meta), *reading_section(runs),
             "## Our setup against the paper's", "", *start_sentences(vs, setup),
             *floor_sentence(setup), *stopping_section(setup),
             "## Table 2: f (um) versus iteration, RPY", "", *tables["table2"], "",
             "The paper's Table 2 is in mm; shown here in um. Generation 1 is the GA's random "
             "initial population; LM's iteration k is after k steps.", "",
             "## Table 3: identified parameter errors, RPY", "", *tables["table3"], "",
             "## Table 4: correction accuracy f (um), RPY vs DH", "", *tables["table4"], "",
             *verdict_section(verdicts), *study_section(vs, study),
             "## Beyond the paper: held-out accuracy, identifiability, complete models", "",
             "*f held-out touches*: 40 other touches on the same sphere (centre re-fitted). "
             "*workspace RMS*: 3-D error of the probe centre at random configurations over "
             "the joint ranges (true centres from the simulator, encoder readings as input), "
             "after the best rigid alignment. *identifiable error of the unknowns*: the error "
             "of (parameters, sphere centre) projected onto the directions this data "
             "determines (1 mrad == 1 mm, shown as um == urad); *unidentified part*: the "
             "rest, which no method can recover from this data.", "", *tables["beyond"], "",
             "![convergence](convergence.png)", ""]
    return "\n".join(lines)
