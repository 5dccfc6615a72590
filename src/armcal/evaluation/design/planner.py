"""`armcal plan`: choose where the artifacts go and how they are touched (optimal design).

Within the scenario's artifact kinds and counts (each artifact may be moved to up to
``placements`` poses), :func:`plan` chooses a pose for every artifact placement and N touches
(point on the artifact + posture: column height and IK branch) that minimise the criterion of
:mod:`armcal.evaluation.design.criterion` (I-optimal by default, D-optimal as an option) over the
candidate set of :mod:`armcal.evaluation.design.space`. The algorithm:

1. *Sequential construction* (Wynn / greedy): placements one at a time (ball bars and plates
   first, then spheres, then cone seats); for each, every candidate pose clear of the placed
   artifacts is tried with a greedy fill of its share of the budget, computed on the exact
   marginal of (parameters, new nuisance) -- and the best pose is kept.
2. *Modified Fedorov exchange* (Cook & Nachtsheim 1980) of touches: each chosen touch in turn
   is swapped for the best candidate of any placement when that lowers the criterion
   (Sherman-Morrison-Woodbury updates), until a pass changes nothing.
3. *Coordinate exchange of placements* (Meyer & Nachtsheim 1995): each placement in turn is
   removed with its touches and the pose search of step 1 is repeated given all the others,
   followed by step 2; kept when the criterion improves.
4. Every chosen touch is re-checked against the final layout (other artifacts are
   obstacles); infeasible ones are dropped, the budget refilled greedily and step 2 repeated.

``strategy = "random"`` draws the poses and touches at random from the same candidate set
(the baseline of the design suite); ``fixed = True`` keeps the scenario's own poses and only
chooses touches.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from armcal.calib.analysis.floor import (
    WORKSPACE_POINTS,
    WORKSPACE_SEED,
    reading_term,
    workspace_joints,
)
from armcal.calib.errors import ArmcalError
from armcal.models.artifacts import Obstacles

from .criterion import Design, prior_sd, workspace_factor
from .space import Placement, Space, clearance, merge_obstacles, poses

ORDER = {"ball_bar": 0, "ball_plate": 0, "sphere": 1, "cone": 2}
GAP = 0.03  # [m] least gap between artifacts
SCREEN = 192  # candidate touches per pose when poses are compared
SEPARATION = np.radians(30.0)  # least angle between a sphere's first (minimum) touches
SPREAD = 0.1  # least spread of a sphere's touch directions (see spread())
POSE_FIELDS = ("center_mm", "direction", "pole")


@dataclass
class Setup:
    """One planning problem: scenario, model, criterion, candidate space, workspace."""

    scenario: object
    model: object
    space: Space
    L: np.ndarray
    prior: np.ndarray
    workspace: np.ndarray  # (W, 4) held-out-style workspace joints
    criterion: str = "i"
    n_poses: int = 160
    seed: int = 0
    reading_um: float = 0.0  # the floor's reading term at the workspace joints [um]
    pools: dict = field(default_factory=dict)

    def design(self) -> Design:
        return Design(self.L, np.diag(self.prior**-2.0), self.criterion)


def setup(scenario, model_spec: str, criterion: str = "i", n_workspace: int = WORKSPACE_POINTS,
          n_poses: int = 160, seed: int = 0, n_directions: int = 64,
          n_heights: int = 7, length_sigma: float = 1e-7, prior_scale: float = 1.0) -> Setup:
    """Everything the designer needs, from the scenario's nominal arm and encoders; the
    prior is the nominal arm's tolerances times ``prior_scale``."""
    from armcal.evaluation.scoring.heldout import reading_sigma_of
    from armcal.evaluation.scoring.terms import case_nominal
    from armcal.models.nominal import tolerances
    from armcal.sim import build_world

    sc = scenario.replace({"errors": {"mode": "none"}, "compliance": {"enabled": False}})
    world = build_world(sc, seed)
    model, x0 = case_nominal(model_spec, scenario)
    free = np.ones(model.n_params, bool)
    pl = scenario.planner
    search = dict(clearance=pl.clearance_mm * 1e-3, stylus_clearance=0.2e-3,
                  column_margin=pl.column_margin_mm * 1e-3,
                  joint_margin=np.radians(pl.joint_margin_deg))
    js = reading_sigma_of(scenario)  # the held-out readings' random error
    space = Space(world.nominal_arm(), search, np.radians(scenario.probe.max_shank_angle_deg),
                  world.probe.ball_radius, pl.table_z_mm * 1e-3, model, x0, free, js,
                  length_sigma, n_directions, n_heights, scenario.probe.force_n)
    # the evaluation set of `armcal identify --floor-at workspace` (the one sampler, seed 0)
    ws = workspace_joints(world.arm.joint_ranges, n_workspace,
                          np.random.default_rng(WORKSPACE_SEED))
    rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(78,)))  # not --seed
    forces = None
    if getattr(model, "compliance", False):  # held-out points carry the trigger force
        u = rng.standard_normal((n_workspace, 3))
        forces = scenario.probe.force_n * u / np.linalg.norm(u, axis=1)[:, None]
    return Setup(scenario, model, space, workspace_factor(model, x0, free, ws, forces),
                 prior_sd(model, tolerances(scenario.arm), free, prior_scale), ws, criterion,
                 n_poses, seed,
                 reading_term(model, x0, ws, js) * 1e6)


# ------------------------------------------------------------------------- slots and pools
def slots(scenario, placements: int = 1) -> list:
    """The artifacts to place: each of the scenario's, ``placements`` times (``NAME``,
    ``NAME-2``, ...), in construction order."""
    out = []
    for a in scenario.artifacts:
        for k in range(placements):
            out.append(replace(a, name=a.name if k == 0 else f"{a.name}-{k + 1}"))
    return sorted(out, key=lambda a: ORDER[a.type])


def _template_key(a) -> tuple:
    d = {k: v for k, v in a.__dict__.items() if k not in ("name", "touches", *POSE_FIELDS)}
    return tuple(sorted((k, str(v)) for k, v in d.items()))


def pool(st: Setup, a) -> list[Placement]:
    """Candidate placements of artifact ``a`` (cached per artifact kind and size)."""
    key = _template_key(a)
    if key not in st.pools:
        st.pools[key] = st.space.place_many(0, a, poses(a, st.n_poses, st.seed))
    return [_renamed(p, a.name, st) for p in st.pools[key]]


def _renamed(p: Placement, name: str, st: Setup) -> Placement:
    from armcal.models.artifacts import layout

    old = p.artifact.name
    if name == old:
        return p
    labels = np.array([name + lab[len(old):] for lab in p.labels], dtype=object)
    minimum = {name + lab[len(old):]: m for lab, m in p.minimum.items()}
    art = replace(p.artifact, name=name)
    lay = layout([art], st.space.ball_radius, st.space.table_z, "design")
    return replace(p, artifact=art, layout=lay, labels=labels, minimum=minimum)


def own_pose(a) -> dict:
    return {k: list(getattr(a, k)) for k in POSE_FIELDS}


def _obstacles(D: Design, st: Setup, skip: int | None = None):
    obs = Obstacles(np.zeros((0, 4)), np.zeros((0, 7)), st.space.table_z)
    for i, p in enumerate(D.placements):
        if i != skip:
            obs = merge_obstacles(obs, p.layout.obstacles)
    return obs


def shares(arts: list, n: int) -> list[int]:
    """Touch budget per artifact: in proportion to its labels, at least its minimum."""
    labels = [_labels(a) for a in arts]
    least = [_least(a) for a in arts]
    if sum(least) > n:
        raise ArmcalError(f"--touches {n}: the scenario's artifacts need at least "
                          f"{sum(least)} touches (4 per sphere, 2 per cone seat)")
    out = [max(m, int(n * k / sum(labels))) for k, m in zip(labels, least, strict=True)]
    out[-1] += n - sum(out)
    return out


def _labels(a) -> int:
    return {"sphere": 1, "cone": 1, "ball_bar": 2, "ball_plate": a.rows * a.cols}[a.type]


def _least(a) -> int:
    return 2 if a.type == "cone" else 4 * _labels(a)


# ------------------------------------------------------------------------- greedy filling
def fill(D: Design, i: int, m: int, rng=None) -> None:
    """Add m touches to placement i greedily (``rng``: at random): first its labels' minimum
    touch counts (each at least ``SEPARATION`` from the label's other directions, so that
    every sphere is probed around), then the best; no candidate twice."""
    p = D.placements[i]
    taken = np.zeros(p.size, bool)
    for a, j in D.touches:
        if a == i:
            taken[j] = True
    for _ in range(m):
        counts = {lab: int(np.sum(taken & (p.labels == lab))) for lab in p.minimum}
        need = {lab: p.minimum[lab] - c for lab, c in counts.items() if c < p.minimum[lab]}
        ok = ~taken
        if need:
            ok &= np.isin(p.labels, list(need))
            for angle in (SEPARATION, SEPARATION / 3):  # relaxed where the reach is narrow
                if (ok & _separated(p, taken, angle)).any():
                    ok &= _separated(p, taken, angle)
                    break
        if not ok.any():
            raise ArmcalError(f"design: placement {p.artifact.name} has too few candidate "
                              "touches for its budget")
        if rng is None:
            g = D.gains(i)
            g[~ok] = np.inf
            j = int(np.argmin(g))
        else:
            j = int(rng.choice(np.flatnonzero(ok)))
        D.add(i, j)
        taken[j] = True


def _separated(p: Placement, taken: np.ndarray, angle: float) -> np.ndarray:
    """(C,) candidates whose direction is at least ``angle`` from every taken direction of
    their own label (seat touches: always)."""
    if p.rows.shape[1] != 1:
        return np.ones(p.size, bool)
    ok = np.ones(p.size, bool)
    for j in np.flatnonzero(taken):
        same = p.labels == p.labels[j]
        ok &= ~same | (p.directions @ p.directions[j] < np.cos(angle))
    return ok


def spread(dirs: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
    """Second principal standard deviation of unit directions ``dirs`` (N, 3) (with each of
    ``extra`` (C, 3) added in turn: (C,)); small when the touches lie on one line or point."""
    dirs = np.asarray(dirs, float).reshape(-1, 3)
    if len(dirs) + (extra is not None) < 2:
        return np.zeros(1 if extra is None else len(extra))
    m2, m1, n = dirs.T @ dirs, dirs.sum(0), len(dirs)
    if extra is None:
        extra, n0 = np.zeros((1, 3)), 0
    else:
        n0 = 1
    M2 = m2 + np.einsum("ci,cj->cij", extra, extra)
    M1 = m1 + extra
    N = n + n0
    cov = M2 / N - np.einsum("ci,cj->cij", M1, M1) / N**2
    return np.sqrt(np.maximum(np.linalg.eigvalsh(cov)[:, 1], 0.0))


def trial(D: Design, p: Placement, m: int) -> float:
    """Criterion after adding placement p with a greedy fill of m touches (exact marginal:
    only the parameters and p's own nuisance are involved), on at most ``SCREEN`` of its
    candidate touches (evenly spread over them)."""
    if p.size > SCREEN:
        idx = np.unique(np.linspace(0, p.size - 1, SCREEN).astype(int))
        p = p.subset(idx)
    T = Design(D.L, D.marginal(), D.criterion)
    T.add_placement(p)
    fill(T, 0, min(m, p.size))
    return T.phi()


def best_pose(D: Design, st: Setup, cands: list[Placement], m: int) -> Placement:
    others = _obstacles(D, st)
    ok = [p for p in cands if clearance(p.layout, others) >= GAP]
    if not ok:
        raise ArmcalError(f"design: no candidate pose of {cands[0].artifact.name} is clear "
                          "of the other artifacts")
    vals = [trial(D, p, m) for p in ok]
    return ok[int(np.argmin(vals))]


# ------------------------------------------------------------------------- exchanges
def exchange_touches(D: Design, max_passes: int = 6) -> int:
    """Modified Fedorov exchange; returns the number of swaps made."""
    swaps = 0
    for _ in range(max_passes):
        changed = 0
        for pos in range(len(D.touches)):
            changed += _swap(D, pos)
        D.refresh()
        swaps += changed
        if not changed:
            break
    return swaps


def _swap(D: Design, pos: int) -> int:
    i, j = D.touches[pos]
    p = D.placements[i]
    lab = p.labels[j]
    mine = [b for a, b in D.touches if a == i and p.labels[b] == lab and b != j]
    keep_label = len(mine) < p.minimum[lab]
    allowed = None
    if p.rows.shape[1] == 1 and spread(p.directions[mine])[0] < SPREAD:
        keep_label = True  # the label would lose its spread: replace within it, spread kept
        allowed = spread(p.directions[mine], p.directions) >= SPREAD
    phi0, before = D.phi(), D.S.copy()
    D.update(i, j, -1)
    phi_out = D.phi()
    chosen = [np.zeros(q.size, bool) for q in D.placements]
    for a, b in D.touches:
        chosen[a][b] = True
    best = (np.inf, None)
    for ii, q in enumerate(D.placements):
        if keep_label and ii != i:
            continue
        g = D.gains(ii)
        mask = chosen[ii].copy()
        if keep_label:
            mask |= q.labels != lab
        if allowed is not None:
            mask |= ~allowed
        if ii == i:
            mask[j] = True  # putting the same touch back is no swap
        g[mask] = np.inf
        jj = int(np.argmin(g))
        if g[jj] < best[0]:
            best = (g[jj], (ii, jj))
    if best[1] is not None and phi_out + best[0] < phi0 - 1e-9 * abs(phi0):
        D.touches[pos] = best[1]
        D.refresh()  # exact after a swap (a downdate of a high-leverage touch is not)
        return 1
    D.S = before
    return 0


def exchange_placements(D: Design, st: Setup, arts: list, rounds: int = 2) -> int:
    """Coordinate exchange of placements; returns the number of poses changed."""
    moved = 0
    for _ in range(rounds):
        changed = 0
        for s in range(len(arts)):
            i = next(k for k, p in enumerate(D.placements) if p.slot == s)
            before, phi0 = D.copy(), D.phi()
            m = len(D.remove_placement(i))
            p = best_pose(D, st, _slot_pool(st, arts, s), m)
            if p.pose == before.placements[i].pose:
                D.__dict__.update(before.__dict__)
                continue
            fill(D, D.add_placement(p), min(m, p.size))
            exchange_touches(D)
            if D.phi() < phi0 - 1e-9 * abs(phi0):
                changed += 1
            else:
                D.__dict__.update(before.__dict__)
        moved += changed
        if not changed:
            break
    return moved


def _slot_pool(st: Setup, arts: list, s: int) -> list[Placement]:
    return [replace(p, slot=s) for p in pool(st, arts[s])]


# ------------------------------------------------------------------------- the plan
@dataclass
class Plan:
    """A design: its placements (with candidate sets) and chosen touches, and its record."""

    design: Design
    artifacts: list  # the slots' ArtifactConfig templates, in slot order
    record: dict


def plan(st: Setup, n: int, placements: int = 1, strategy: str = "optimal",
         fixed: bool = False) -> Plan:
    """Design N touches (see the module docstring)."""
    t0 = time.perf_counter()
    arts = slots(st.scenario, 1 if fixed else placements)
    budget = shares(arts, n)
    unknowns = int(st.space.free.sum()) + sum(3 * _labels(a) for a in arts)
    if n + sum(a.rows * a.cols * 2 - a.rows - a.cols if a.type == "ball_plate" else
               a.type == "ball_bar" for a in arts) < unknowns:
        raise ArmcalError(f"--touches {n}: {st.model.name} with these artifacts has {unknowns} "
                          "unknowns (parameters, centres, seat points); a calibration needs "
                          "at least as many residuals")
    rng = np.random.default_rng(st.seed) if strategy == "random" else None
    D = st.design()
    n_cand = 0
    for s, a in enumerate(arts):
        if fixed:
            p = st.space.place(s, a, own_pose(a), _scenario_obstacles(st, a), strict=False)
            if p is None:
                raise ArmcalError(f"{st.scenario.source}: artifact {a.name} is not reachable "
                                  "from enough articulations for the designer")
            cands = [p]
        else:
            cands = _slot_pool(st, arts, s)
        n_cand += sum(c.size for c in cands)
        if rng is not None:
            others = _obstacles(D, st)
            ok = [c for c in cands if clearance(c.layout, others) >= GAP]
            p = ok[int(rng.integers(len(ok)))]
        elif len(cands) > 1:
            p = best_pose(D, st, cands, budget[s])
        else:
            p = cands[0]
        fill(D, D.add_placement(p), min(budget[s], p.size), rng)
    swaps = moved = 0
    if rng is None:
        swaps = exchange_touches(D)
        if not fixed:
            moved = exchange_placements(D, st, arts)
    dropped = finalise(D, st, n, rng)
    record = {"strategy": strategy, "criterion": st.criterion, "fixed_placements": fixed,
              "n_touches": len(D.touches), "n_placements": len(D.placements),
              "candidate_poses": {a.name: len(_slot_pool(st, arts, s)) if not fixed else 1
                                  for s, a in enumerate(arts)},
              "candidate_touches": n_cand, "swaps": swaps, "placement_moves": moved,
              "dropped_by_final_check": dropped, "seconds": time.perf_counter() - t0}
    return Plan(D, arts, record)


def _scenario_obstacles(st: Setup, a):
    from armcal.models.artifacts import layout

    others = [b for b in st.scenario.artifacts if b.name != a.name]
    if not others:
        return None
    return layout(others, st.space.ball_radius, st.space.table_z, "design").obstacles


def finalise(D: Design, st: Setup, n: int, rng=None) -> int:
    """Rebuild every placement's candidates against the final layout, keep the touches that
    stay feasible, refill to n and exchange again. Returns the number of touches dropped."""
    old = list(D.placements)
    kept = []
    for i, p in enumerate(old):
        q = st.space.place(p.slot, p.artifact, p.pose, _obstacles(D, st, skip=i), strict=False)
        if q is None:
            raise ArmcalError(f"design: placement {p.artifact.name} lost its reach among the "
                              "other artifacts")
        index = {_key(q, j): j for j in range(q.size)}
        kept.append((q, [index.get(_key(p, j)) for a, j in D.touches if a == i]))
    D.placements = [q for q, _ in kept]
    D.touches = [(i, j) for i, (_, js) in enumerate(kept) for j in js if j is not None]
    D.refresh()
    dropped = n - len(D.touches)
    for i in range(len(D.placements)):
        short = _short(D, i)
        if short:
            fill(D, i, short, rng)
    while len(D.touches) < n:
        free = [i for i, p in enumerate(D.placements)
                if sum(a == i for a, _ in D.touches) < p.size]
        if not free:
            raise ArmcalError(f"design: the placements have fewer than {n} candidate touches")
        i = free[int(np.argmin([_best_gain(D, i) for i in free]))] if rng is None \
            else free[int(rng.integers(len(free)))]
        fill(D, i, 1, rng)
    if rng is None:
        exchange_touches(D)
    return dropped


def _key(p: Placement, j: int) -> tuple:
    return (p.labels[j], *np.round(p.directions[j], 9), *np.round(p.joints[j], 9))


def _short(D: Design, i: int) -> int:
    p = D.placements[i]
    have = [p.labels[j] for a, j in D.touches if a == i]
    return sum(max(0, m - have.count(lab)) for lab, m in p.minimum.items())


def _best_gain(D: Design, i: int) -> float:
    g = D.gains(i)
    for a, j in D.touches:
        if a == i:
            g[j] = np.inf
    return float(g.min())
