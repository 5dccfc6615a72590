"""Leave one tool position out (LOPO): the real-data evaluation of ball-in-socket units.

A unit (a MUKCa folder, :mod:`armcal.calib.io.mukca`) holds K tool positions, each two
sockets a nominal distance apart. For every position P and every model spec: calibrate on
the other K - 1 positions (their touches, socket points and socket lengths; P's touches are
never passed to the fit), predict the ball centres of P's postures with that calibration and
score them (:mod:`armcal.evaluation.scoring.sockets`). Calibrations that need no fit are
scored the same way on every position: ``nominal`` (the arm file's geometry) and ``peer``
(another party's calibrated arm file, e.g. MUKCa's published URDF of the unit; which
positions it was fitted to is not known).

Shapes: joints (N, n_joints) SI; ball centres (N, 3) [m]. One record per (unit, spec,
position): :data:`RECORD_FIELDS`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.data import ProbeData
from armcal.calib.io.mukca import SOCKETS, read_mukca_unit
from armcal.evaluation.scoring.sockets import score_position

#: what needs no fit: the arm file's geometry, and a peer's calibrated arm file
NOMINAL, PEER = "nominal", "peer"
RECORD_FIELDS = ("unit", "spec", "weights", "position", "consistency_um",
                 "distance_error_um", "n_train_positions", "n_train_touches",
                 "n_heldout_touches", "rank", "n_unknowns", "outer", "status", "seconds")
WEIGHTINGS = ("unit", "per-artifact")


@dataclass(frozen=True)
class Unit:
    """One unit's touches: ``data`` (labels ``<position>/hole_<k>``), its positions (sorted),
    the socket distance [m]."""

    name: str
    folder: str
    data: ProbeData
    positions: tuple[str, ...]
    distance: float

    def sockets(self, position: str) -> tuple[str, str]:
        return tuple(f"{position}/{s}" for s in SOCKETS)

    def joints_of(self, label: str) -> np.ndarray:
        return self.data.joints[self.data.labels == label]


def load_unit(folder: str, n_joints: int, distance: float = 0.05) -> Unit:
    data, _, positions = read_mukca_unit(folder, n_joints, distance)
    if len(positions) < 3:
        raise ArmcalError(f"{folder}: {len(positions)} tool position(s); leaving one out needs "
                          "at least 3 (two to calibrate on)")
    return Unit(Path(folder).name, str(folder), data, tuple(positions), distance)


def training_set(unit: Unit, held_out: str):
    """(ProbeData, artifacts dict) of every position but ``held_out``."""
    keep = [p for p in unit.positions if p != held_out]
    labels = {lab for p in keep for lab in unit.sockets(p)}
    rows = np.array([lab in labels for lab in unit.data.labels])
    data = unit.data.subset(rows, f"{unit.folder} without {held_out}")
    arts = {"points": [lab for p in keep for lab in unit.sockets(p)],
            "lengths": [{"a": unit.sockets(p)[0], "b": unit.sockets(p)[1],
                         "length_mm": unit.distance * 1e3} for p in keep]}
    return data, arts, keep


def fit(arm, spec: str, data: ProbeData, arts: dict, weights: str):
    """(model, params, info) of one calibration of ``spec`` on ``data`` with LM (the terms'
    priors off: the geometry and the terms are fitted freely on the rank rule's subspace)."""
    from armcal.calib import get_model
    from armcal.calib.problem.artifacts import artifacts_from_dict
    from armcal.calib.problem.residuals import Problem
    from armcal.calib.solvers.calibrators import calibrate
    from armcal.calib.solvers.variance import calibrate_per_artifact

    model = get_model(spec, arm)
    if model.terms and getattr(model, "compliance", False):
        raise ArmcalError(f"{spec}: the compliance term needs a probe force; the real-data "
                          "evaluation takes rpy, dh, mdh, poe with elastic, elastic3, encoderK")
    x0 = model.nominal(model.base.nominal_params) if model.terms else model.nominal_params
    problem = Problem(model, data, artifacts_from_dict(arts, data.source), x0)
    options = {"term_priors": "none"} if model.terms else {}
    if weights == "per-artifact":
        res, _, outer = calibrate_per_artifact(problem, "lm", **options)
    else:
        res, outer = calibrate(problem, "lm", **options), 0
    return model, res.params, {"rank": int(res.rank), "n_unknowns": int(res.n_unknowns),
                               "outer": int(outer), "status": res.status}


@cache
def _arm(path: str, tool_link: str | None):
    from armcal.models.arms import load_arm

    return load_arm(path, tool_link)


@cache
def _unit(folder: str, n_joints: int, distance: float) -> Unit:
    return load_unit(folder, n_joints, distance)


def _score(unit: Unit, position: str, tips) -> dict:
    a, b = unit.sockets(position)
    return score_position(tips(unit.joints_of(a)), tips(unit.joints_of(b)), unit.distance)


def evaluate_fold(task: dict) -> dict:
    """One record (:data:`RECORD_FIELDS`) of ``task``: {arm, tool_link, folder, distance,
    spec, position, weights, peer (path or None)}."""
    started = time.perf_counter()
    arm = _arm(task["arm"], task["tool_link"])
    unit = _unit(task["folder"], arm.n_joints, task["distance"])
    pos, spec = task["position"], task["spec"]
    rec = dict.fromkeys(RECORD_FIELDS)
    rec.update(unit=unit.name, spec=spec, position=pos,
               n_heldout_touches=sum(len(unit.joints_of(lab)) for lab in unit.sockets(pos)))
    if spec == NOMINAL:
        rec.update(_score(unit, pos, arm.tips), status="no fit")
    elif spec == PEER:
        peer = _arm(task["peer"], task["tool_link"] or arm.tool_link)
        rec.update(_score(unit, pos, peer.tips), status="no fit")
    else:
        data, arts, keep = training_set(unit, pos)
        model, params, info = fit(arm, spec, data, arts, task["weights"])
        rec.update(_score(unit, pos, lambda q: model.tips(params, q)), **info,
                   weights=task["weights"], n_train_positions=len(keep),
                   n_train_touches=len(data))
    rec["seconds"] = time.perf_counter() - started
    return rec


def check_peer(arm, peer_path: str, tool_link: str | None) -> None:
    """The peer's arm file must have the arm's joints, in the same order (its chain ends at
    ``tool_link``, default the arm's own tool link)."""
    peer = _arm(peer_path, tool_link or arm.tool_link)
    if peer.joint_names != arm.joint_names:
        raise ArmcalError(f"{peer_path}: joints {', '.join(peer.joint_names)}; expected the "
                          f"arm's {', '.join(arm.joint_names)}")


def tasks(arm_path: str, tool_link, folders, specs, weights: str, peers=None,
          distance: float = 0.05) -> list[dict]:
    """Every (unit, spec, position) task; ``peers``: a peer arm file per folder or None."""
    if weights not in WEIGHTINGS:
        raise ArmcalError(f"weights {weights!r}: expected one of {', '.join(WEIGHTINGS)}")
    arm = _arm(arm_path, tool_link)
    out = []
    for k, folder in enumerate(folders):
        unit = _unit(str(folder), arm.n_joints, distance)
        peer = peers[k] if peers else None
        if peer is not None:
            check_peer(arm, peer, tool_link)
        names = [NOMINAL] + ([PEER] if peer else []) + list(specs)
        out += [dict(arm=arm_path, tool_link=tool_link, folder=str(folder), distance=distance,
                     spec=s, position=p, weights=weights, peer=peer)
                for s in names for p in unit.positions]
    return out


def run_tasks(todo: list[dict], workers: int = 1, progress=None) -> list[dict]:
    """Records of every task, in task order; ``workers`` processes (1: this one);
    ``progress()`` is called after each task."""
    if workers <= 1:
        out = []
        for t in todo:
            out.append(evaluate_fold(t))
            if progress:
                progress()
        return out
    from concurrent.futures import ProcessPoolExecutor

    # the slowest first, so that the pool does not end on one long fit
    order = sorted(range(len(todo)), key=lambda i: todo[i]["spec"] in (NOMINAL, PEER))
    out = [None] * len(todo)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(evaluate_fold, todo[i]): i for i in order}
        from concurrent.futures import as_completed

        for f in as_completed(futures):
            out[futures[f]] = f.result()
            if progress:
                progress()
    return out
