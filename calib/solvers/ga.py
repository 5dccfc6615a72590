"""The paper's genetic algorithms: the general GA and the "normalized" GA (Zhao et al. 2016).

What the paper says (docs/paper.md §4), and the reading implemented here. Every choice the
paper leaves open is a named option of :func:`genetic_algorithm`; the defaults are the reading
we consider most faithful, and ``extra["options"]`` of the result records what was used.

* "Real coding normalised to [0, 1]: each of the 24 genes s_i in [0, 1] maps to a parameter
  range; gene positions are decimal digits (0-9)." -> ``coding="decimal"``: a gene is an
  integer of ``digits`` (default 6) decimal digits, s = G / 10^digits, and the parameter is
  ``start + (2 s - 1) * half_width`` (s = 0.5 is the start, by default the nominal).
  ``coding="real"`` keeps s as a float instead. Genes exist for the Problem's *free*
  parameters only (the mask is honoured; fixed parameters stay at their nominal).
* Parameter ranges (not given in the paper) -> ``half_width``: per kind, default
  +-0.2 deg for angles, +-0.2 mm for lengths, +-500 ppm for ratios (about twice the largest
  errors of the paper's Table 3), or one value per free parameter [SI].
* Sphere centres (the paper's f needs C, the paper does not say how C is found): always
  solved per individual (its best-fit sphere; shared radius if fitted), so genes are only
  model parameters. (Centres as genes would add 3 genes per sphere to a search whose f is
  then never better than with the solved centres; not offered.)
* "Initial population n = 40, random in [0, 1]^24" -> ``population=40``, ``init="random"``
  (``"random+start"`` puts the start point in as one individual).
* Selection is not named beyond elitism -> ``selection="roulette"`` (fitness-proportional on
  F = Cmax - f, the classic pairing with that fitness) or ``"tournament"`` (binary).
* "De Jong elitism: if generation g+1 lacks the best individual of g it is added as
  individual n+1" -> ``elitism="append"``: if no offspring is as good as g's best, the best
  is appended, so a generation has n or n+1 individuals (selection always draws n parents);
  ``"replace_worst"`` keeps n by replacing the worst offspring; ``"none"`` disables it.
  The paper does not say whether its *general* GA is elitist; here both are by default (the
  comparison isolates the adaptive operators, and the history contract needs best-f
  monotone).
* Crossover/mutation operators on decimal genes (not given) -> ``crossover="single_point"``:
  one cut in the string of all genes' digits (within a gene: its leading digits from one
  parent, the rest from the other); ``"uniform"`` (genes swapped with p 0.5) and
  ``"arithmetic"`` (blend with a random weight) are offered. ``mutation="digit"``: one random
  digit of the gene is replaced by a random digit (step sizes spread over every decimal
  scale); ``"uniform"``: the gene is redrawn in [0, 1].
* "Pm" per individual or per gene (not given) -> ``mutation_unit="gene"`` (each gene mutates
  with probability Pm, Srinivas & Patnaik's per-bit reading); ``"individual"``: with
  probability Pm one random gene of the individual mutates.
* Srinivas-Patnaik: ``Pc = k1 (Fmax - F') / (Fmax - Favg)`` if F' >= Favg else k2;
  ``Pm = k3 (Fmax - Fj) / (Fmax - Favg)`` if Fj >= Favg else k4; k1 = k2 = 1, k3 = k4 = 0.5;
  F = Cmax - f with Cmax the largest f of the current generation. F' is the larger fitness of
  the two parents; Fj is taken as the fitness of the parent in that slot (offspring are not
  evaluated twice). When Fmax = Favg (the formula is 0/0) -> ``flat_rates="high"`` uses k2 and
  k4 (a collapsed population is disrupted; elitism keeps the best), ``"zero"`` uses 0.
* ``pm_min`` (not in the paper; default 0 = the paper's formula): the mutation rate of every
  slot is floored at ``pm_min``. Srinivas-Patnaik give the fittest individuals Pm = 0, while
  in this search progress comes from small mutations of the best; the floor is the named
  option for studying that (docs/paper-repro.md). It applies to the general GA's fixed
  ``pm`` too.
* General GA: fixed Pc = 0.65, Pm = 0.05 with the same coding and operators.
* "Stop when f <= 10 um or after 1000 generations" -> ``target_um=10``,
  ``max_generations=1000``; generation 1 is the random initial population.

Engines (``engine``, not the paper's: how, not what). ``"compiled"`` (default) runs whole
generations in one compiled call (:mod:`calib.solvers.gakernel`); ``"python"`` is the plain Python
generation (:func:`python_generation`, numpy per operator), kept as the reference and the
benchmark's baseline. Both draw the same random numbers in the same order and compute the
same floats: for a seed they return the same result bit for bit (the compiled engine does
not evaluate an offspring identical to its parent again, so its ``evaluations`` are fewer).
Chains without the compiled FK (none of :mod:`calib.kinematics.models`) run the Python engine. With
the compiled engine, history ``seconds`` are measured every :data:`CHUNK` generations and
interpolated in between, and the callback receives the entries after each such chunk.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import ArmcalError
from ..problem.residuals import Problem
from . import gakernel
from .options import GAOptions
from .population import History, PopulationObjective, SearchSpace, start_vector
from .result import CalibrationResult, finish

#: the GA's stopping states -> ``fit_status`` (:data:`calib.solvers.result.FIT_STATUSES`)
_FIT_STATUS = {"max_iterations": "generation_cap", "target_reached": "target_reached",
               "failed": "failed"}
#: generations per compiled call (the history's ``seconds`` are measured at these steps)
CHUNK = 64


@dataclass
class _State:
    """The GA between generations: population genes (m, n_genes) and f (m,), the best."""

    genes: np.ndarray
    f: np.ndarray
    best_g: np.ndarray
    best_f: float
    gen: int = 1
    status: str = "max_iterations"
    message: str = ""


def genetic_algorithm(problem: Problem, u0: np.ndarray | None = None, *,
                      adaptive: bool = True, seed: int | None = None, callback=None,
                      method: str | None = None, **options) -> CalibrationResult:
    """The paper's GA: adaptive (normalized GA) or with fixed ``pc``/``pm`` (general GA).

    problem: the calibration problem; u0: (n_unknowns,) start, whose free parameters are the
    centre of the search box (default: nominal). Options: :class:`calib.solvers.options.GAOptions`,
    explained in the module docstring. History entries add ``population_best_um`` (best f
    of that generation; never increases with elitism), ``population_size`` and, from
    generation 2, ``pc_mean``, ``pm_mean``.
    """
    method = method or ("nga" if adaptive else "ga")
    opts = GAOptions.from_kwargs(method, **options)
    started = time.perf_counter()
    u_start = start_vector(problem, u0, method)
    space = SearchSpace(problem, u_start[: problem.n_free], opts.half_width, method)
    objective = PopulationObjective(problem)
    rng = np.random.default_rng(seed)
    hist = History(callback)
    ops = _Operators(rng, space.n, opts.coding, opts.digits, opts.crossover, opts.mutation,
                     opts.mutation_unit)
    genes = ops.random(opts.population)
    if opts.init == "random+start":
        genes[0] = ops.centre()
    f = objective(space.from_genes(ops.to_unit(genes)))
    ib = int(np.argmin(f))
    state = _State(genes, f, genes[ib].copy(), float(f[ib]),
                   message=f"stopped after {opts.max_generations} generations")
    hist.record(1, state.best_f, objective.evaluations,
                population_best_um=float(f.min()) * 1e6, population_size=len(f))
    compiled = opts.engine == "compiled" and objective.evaluator(opts.population).fast
    run = _run_compiled if compiled else _run_python
    run(state, rng, ops, space, objective, hist, opts, adaptive)
    # the best individual's unknowns, solved again (an individual's f and centres do not
    # depend on the population it is evaluated in)
    evaluations = objective.evaluations
    best_u = objective.solve(space.from_genes(ops.to_unit(state.best_g[None])))[1][0]
    options_used = dict(adaptive=adaptive, **opts.as_dict())
    options_used["half_width"] = space.half_width.tolist()
    return finish(problem, best_u, method=method, status=state.status, message=state.message,
                  iterations=state.gen, evaluations=evaluations, history=hist.entries,
                  started=started, extra={"options": options_used},
                  fit_status=_FIT_STATUS[state.status])


def _stop_check(state: _State, opts: GAOptions) -> bool:
    """True (and status, message set) when a stopping rule holds before the next generation."""
    target = opts.target_um
    if target is not None and state.best_f * 1e6 <= target:
        state.status = "target_reached"
        state.message = f"f <= {target} um after {state.gen} generations"
        return True
    return state.gen >= opts.max_generations


# ------------------------------------------------------------------ the Python engine
def _run_python(state, rng, ops, space, objective, hist, opts, adaptive) -> None:
    """Generations in Python (numpy per operator) until a stopping rule holds."""
    while not _stop_check(state, opts):
        state.gen += 1
        rates = python_generation(state, rng, ops, space, objective, opts, adaptive)
        if rates is None:
            state.status, state.message = "failed", "every individual's f is non-finite"
            return
        pcs, pms = rates
        hist.record(state.gen, state.best_f, objective.evaluations,
                    population_best_um=float(state.f.min()) * 1e6,
                    population_size=len(state.f),
                    pc_mean=float(pcs.mean()) if pcs.size else 0.0,
                    pm_mean=float(pms.mean()))


def python_generation(state, rng, ops, space, objective, opts, adaptive):
    """One generation in plain Python (the reference for :mod:`calib.solvers.gakernel`): state
    updated in place; returns (pcs, pms), or None when no individual's f is finite."""
    f, n = state.f, opts.population
    fs = np.where(np.isfinite(f), f, np.nanmax(np.where(np.isfinite(f), f, -np.inf)) * 2)
    if not np.any(np.isfinite(fs)):
        return None
    F = fs.max() - fs  # F = Cmax - f
    parents = _select(rng, F, n, opts.selection)
    pcs, pms = _rates(F, parents, n, opts, adaptive)
    children = ops.mutate(ops.crossover(state.genes[parents], pcs), pms)
    fc = objective(space.from_genes(ops.to_unit(children)))
    if opts.elitism != "none" and not np.min(fc) <= state.best_f:
        if opts.elitism == "append":
            children = np.concatenate([children, state.best_g[None]])
            fc = np.concatenate([fc, [state.best_f]])
        else:
            w = int(np.argmax(np.where(np.isfinite(fc), fc, np.inf)))
            children[w], fc[w] = state.best_g, state.best_f
    state.genes, state.f = children, fc
    ib = int(np.argmin(fc))
    if fc[ib] < state.best_f:
        state.best_g, state.best_f = children[ib].copy(), float(fc[ib])
    return pcs, pms


def _rates(F, parents, n, opts, adaptive):
    """(pcs (n // 2,), pms (n,)): Srinivas-Patnaik or fixed rates, floored at pm_min."""
    Fp = F[parents]
    Fa, Fb = Fp[0::2][: n // 2], Fp[1::2][: n // 2]
    Fmax, Favg = F.max(), F.mean()
    if adaptive:
        pcs = _sp_rate(np.maximum(Fa, Fb), Fmax, Favg, opts.k1, opts.k2, opts.flat_rates)
        pms = _sp_rate(Fp, Fmax, Favg, opts.k3, opts.k4, opts.flat_rates)
    else:
        pcs = np.full(n // 2, opts.pc)
        pms = np.full(n, opts.pm)
    if opts.pm_min > 0.0:
        pms = np.maximum(pms, opts.pm_min)
    return pcs, pms


# ---------------------------------------------------------------- the compiled engine
def _run_compiled(state, rng, ops, space, objective, hist, opts, adaptive) -> None:
    """Generations in :func:`calib.solvers.gakernel.run_generations`, CHUNK at a time."""
    args = _kernel_args(ops, space, objective, opts, adaptive)
    n = opts.population
    pop = np.empty((n + 1, space.n))  # float64 genes (decimal ones are exact integers)
    f = np.empty(n + 1)
    m = len(state.f)
    pop[:m], f[:m] = state.genes, state.f
    best_g = state.best_g.astype(float)
    target = -1.0 if opts.target_um is None else float(opts.target_um)
    records = np.empty((gakernel.N_RECORD, CHUNK))
    evaluations = objective.evaluations
    t0 = time.perf_counter() - hist.started
    while True:
        code, gen, m, best_f, k = gakernel.run_generations(
            rng, pop, f, m, best_g, state.best_f, state.gen, (opts.max_generations, target),
            *args, records)
        t1 = time.perf_counter() - hist.started
        for i in range(k):
            evaluations += int(records[5, i])
            hist.record(state.gen + 1 + i, records[0, i], evaluations,
                        seconds=t0 + (t1 - t0) * (i + 1) / k,
                        population_best_um=float(records[1, i]) * 1e6,
                        population_size=int(records[2, i]), pc_mean=float(records[3, i]),
                        pm_mean=float(records[4, i]))
        state.gen, state.best_f, t0 = gen, float(best_f), t1
        if code != gakernel.CONTINUE:
            break
    dtype = state.genes.dtype
    m = max(m, 1)
    state.genes, state.f = pop[:m].astype(dtype), f[:m].copy()
    state.best_g = best_g.astype(dtype)
    objective.evaluations = evaluations
    if code == gakernel.TARGET_REACHED:
        _stop_check(state, opts)
    elif code == gakernel.FAILED:
        state.status, state.message = "failed", "every individual's f is non-finite"


def _kernel_args(ops, space, objective, opts, adaptive) -> tuple:
    """(operator codes, rate settings, objective, work arrays) of the compiled engine."""
    c = gakernel.CODES
    n = opts.population
    codes = (c["selection"][opts.selection], c["crossover"][opts.crossover],
             c["mutation"][opts.mutation], c["mutation_unit"][opts.mutation_unit],
             c["elitism"][opts.elitism], ops.decimal, ops.D, float(ops.scale))
    rates = (bool(adaptive), opts.flat_rates == "high", opts.pc, opts.pm, opts.k1, opts.k2,
             opts.k3, opts.k4, opts.pm_min)
    ev = objective.evaluator(n)
    p = objective.problem
    evaluator = (ev.chain, ev.terms, ev.spheres, ev.points, ev.n_res, ev.fit)
    decoding = (space.centre, space.half_width, np.flatnonzero(p.free).astype(np.int64),
                np.ascontiguousarray(p.nominal, dtype=float), ops.decimal, float(ops.scale))
    work = (np.empty(n + 1), np.empty(n, np.int64), np.empty(n // 2), np.empty(n),
            np.empty((n, space.n)), np.empty(n))
    return codes, rates, (decoding, evaluator), work


def _sp_rate(Fx, Fmax, Favg, ka, kb, flat_rates):
    """Srinivas-Patnaik rate: ka (Fmax - Fx) / (Fmax - Favg) if Fx >= Favg else kb."""
    span = Fmax - Favg
    if not span > 1e-12 * max(abs(Fmax), 1e-300):
        return np.full(np.shape(Fx), kb if flat_rates == "high" else 0.0)
    rate = np.where(Fx >= Favg, ka * (Fmax - Fx) / span, kb)
    return np.clip(rate, 0.0, 1.0)


def _select(rng, F, n, selection):
    """n parent indices from fitness F (>= 0)."""
    if selection == "tournament":
        a = rng.integers(0, F.size, n)
        b = rng.integers(0, F.size, n)
        return np.where(F[a] >= F[b], a, b)
    total = F.sum()
    r = rng.random(n)
    if not total > 0:  # all equal: uniform
        return np.minimum((r * F.size).astype(int), F.size - 1)
    cdf = np.cumsum(F) / total
    return np.minimum(np.searchsorted(cdf, r, side="right"), F.size - 1)


class _Operators:
    """Crossover and mutation on genes: int64 decimal strings or floats in [0, 1]."""

    def __init__(self, rng, n_genes, coding, digits, crossover, mutation, unit):
        self.rng = rng
        self.n_genes = n_genes
        self.decimal = coding == "decimal"
        self.D = digits
        self.scale = 10**digits
        self.kind = crossover
        self.mutation = mutation
        self.unit = unit

    def random(self, n):
        if self.decimal:
            return self.rng.integers(0, self.scale, size=(n, self.n_genes), dtype=np.int64)
        return self.rng.random((n, self.n_genes))

    def centre(self):
        if self.decimal:
            return np.full(self.n_genes, self.scale // 2, dtype=np.int64)
        return np.full(self.n_genes, 0.5)

    def to_unit(self, g):
        return g / self.scale if self.decimal else g

    def crossover(self, pool, pcs):
        """Pairs (0, 1), (2, 3), ... of the mating pool cross with probability pcs[pair]."""
        rng, out = self.rng, pool.copy()
        n_pairs = pcs.size
        a, b = pool[0: 2 * n_pairs: 2], pool[1: 2 * n_pairs: 2]
        do = rng.random(n_pairs) < pcs
        ng = self.n_genes
        if self.kind == "single_point":
            D = self.D if self.decimal else 1
            cut = rng.integers(1, ng * D, n_pairs) if ng * D > 1 else np.zeros(n_pairs, int)
            g, m = cut // D, cut % D
            col = np.arange(ng)[None]
            from_a = col < g[:, None]
            c1, c2 = np.where(from_a, a, b), np.where(from_a, b, a)
            if self.decimal:
                rows = np.arange(n_pairs)
                gi = np.minimum(g, ng - 1)
                place = 10 ** (self.D - m)
                ag, bg = a[rows, gi], b[rows, gi]
                c1[rows, gi] = np.where(g < ng, (ag // place) * place + bg % place, c1[rows, gi])
                c2[rows, gi] = np.where(g < ng, (bg // place) * place + ag % place, c2[rows, gi])
        elif self.kind == "uniform":
            swap = rng.random(a.shape) < 0.5
            c1, c2 = np.where(swap, b, a), np.where(swap, a, b)
        else:  # arithmetic
            lam = rng.random((n_pairs, 1))
            c1 = lam * a + (1 - lam) * b
            c2 = (1 - lam) * a + lam * b
            if self.decimal:
                c1 = np.clip(np.rint(c1), 0, self.scale - 1).astype(np.int64)
                c2 = np.clip(np.rint(c2), 0, self.scale - 1).astype(np.int64)
        out[0: 2 * n_pairs: 2] = np.where(do[:, None], c1, a)
        out[1: 2 * n_pairs: 2] = np.where(do[:, None], c2, b)
        return out

    def mutate(self, genes, pms):
        rng, n, ng = self.rng, genes.shape[0], self.n_genes
        if self.unit == "gene":
            mask = rng.random((n, ng)) < pms[:, None]
        else:
            hit = rng.random(n) < pms
            which = rng.integers(0, ng, n)
            mask = np.zeros((n, ng), bool)
            mask[np.arange(n), which] = hit
        if self.mutation == "digit":
            pos = rng.integers(0, self.D, size=(n, ng))
            new = rng.integers(0, 10, size=(n, ng), dtype=np.int64)
            place = 10 ** (self.D - 1 - pos)
            old = (genes // place) % 10
            mutated = genes + (new - old) * place
        else:
            fresh = self.random(n)
            mutated = fresh
        return np.where(mask, mutated, genes)


def general_ga(problem: Problem, u0=None, **options) -> CalibrationResult:
    """The paper's general GA: fixed Pc = 0.65, Pm = 0.05 (``pc``, ``pm`` options)."""
    _no_adaptive("ga", options)
    return genetic_algorithm(problem, u0, adaptive=False, **options)


def normalized_ga(problem: Problem, u0=None, **options) -> CalibrationResult:
    """The paper's normalized GA: Srinivas-Patnaik adaptive Pc/Pm, De Jong elitism."""
    _no_adaptive("nga", options)
    return genetic_algorithm(problem, u0, adaptive=True, **options)


def _no_adaptive(method: str, options: dict) -> None:
    if "adaptive" in options:
        raise ArmcalError(f"{method}: unknown option(s) ['adaptive']; the method fixes it "
                          "(ga: fixed rates, nga: adaptive)")
