"""The design criterion: predicted held-out error of a touch plan, from nominal information only.

Unknowns: the model's free parameters p (n, column units mrad / mm / 1e-3) and each placed
artifact's nuisance unknowns (centres, seat points; mm). A touch adds its rows g (weighted by
the reading noise, so unit variance) to the information ``F = P0 + sum g^T g``; ``P0`` is the
prior: parameters ~ N(nominal, diag(prior_sd^2)) with ``prior_sd`` the nominal arm's
tolerances (:func:`prior_sd`, ``models.nominal.tolerances``), nuisance ~ N(placed,
(100 mm)^2). Sigma = F^-1 is the posterior covariance.

Workspace: J_w (3W, n) the model's tip Jacobian at W random workspace configurations (the
held-out sampler of the suites, :meth:`sim.TrueArm.random_joints`) with what the best rigid
alignment absorbs projected out; ``M = J_w^T J_w / W = L L^T`` (L: n x r, r = the rank of the
subspace that moves aligned workspace tips).

* I-optimal (default): ``phi = trace(L^T Sigma_pp L)`` -- the predicted mean squared aligned
  held-out error [m^2] due to the parameters. A direction the plan leaves unidentified keeps
  its prior variance, so a plan cannot win by leaving directions unidentified.
* D-optimal (option): ``phi = log det(L^T Sigma_pp L)`` on the same subspace (Bayesian Ds).

Adding (removing) a block of b rows G changes Sigma by the Woodbury formula; :meth:`Design.gains`
evaluates that change of phi for every candidate touch at once (exchange algorithms).
"""

from __future__ import annotations

import numpy as np

from armcal.calib.analysis.floor import rigid_motion_basis

PRIOR_NUISANCE_MM = 100.0


def workspace_factor(model, nominal, free, joints, forces=None) -> np.ndarray:
    """L (n_free, r): ``L L^T`` = the aligned workspace moment matrix (column units, [m^2]).
    ``forces`` (W, 3) [N]: probe loads of the workspace points, for models with load terms."""
    extra = {} if forces is None else {"forces": forces}
    tips, Jp = model.jacobian_params(nominal, joints, **extra)
    A = (Jp[..., free] * model.column_scales[free]).reshape(3 * len(joints), -1)
    G = rigid_motion_basis(tips)
    A = A - G @ np.linalg.lstsq(G, A, rcond=None)[0]
    lam, U = np.linalg.eigh(A.T @ A / len(joints))
    keep = lam > 1e-10 * lam.max()
    return U[:, keep] * np.sqrt(lam[keep])


def prior_sd(model, tolerances: dict, free, scale: float = 1.0) -> np.ndarray:
    """(n_free,) prior standard deviation of each free parameter in column units, from the
    nominal arm's tolerances (``models.nominal.tolerances``: one sd each), times ``scale``
    (design checks: 1/3 and 3). Joint zeros add to alpha_1..3 (RPY family) and theta_1..3
    (DH family) and the column zero to dz_0 / d_0; column tilt and scale are the rpy+/POE
    column terms and an encoder term's ``encoder.d0.scale``; encoder harmonic components
    (a_k, b_k) the eccentricity (k = 1) or graduation amplitude / sqrt 2 (random phase);
    compliances their tolerance; other parameters by kind (angle, length)."""
    t = tolerances
    ang, length = np.radians(t["frame_angle_deg"]) * 1e3, t["frame_length_mm"]
    out = []
    for p in model.parameters:
        if p.name.startswith(("tilt_", "axis_a_0", "axis_b_0")):
            sd = np.radians(t["column_tilt_deg"]) * 1e3
        elif p.kind == "ratio":
            sd = t["column_scale_ppm"] * 1e-3
        elif p.name in ("alpha_1", "alpha_2", "alpha_3", "theta_1", "theta_2", "theta_3"):
            sd = np.hypot(ang, np.radians(t["joint_zero_deg"]) * 1e3)
        elif p.name in ("dz_0", "d_0"):
            sd = np.hypot(length, t["column_zero_mm"])
        elif p.kind in ("angle", "length"):
            sd = ang if p.kind == "angle" else length
        elif p.kind == "fine_angle":  # encoder harmonic components (a_k, b_k)
            first = p.name.endswith(("a1", "b1"))
            amp = t["encoder_eccentricity_arcsec" if first else "encoder_graduation_arcsec"]
            sd = np.radians(amp / 3600) * 1e3 / np.sqrt(2)
        elif p.kind == "compliance":
            sd = t["compliance_urad_per_n_m"] * 1e-6 / p.column_scale
        else:  # other error terms: one column unit of their kind
            sd = 1.0
        out.append(scale * sd)
    return np.asarray(out)[free]


class Design:
    """Posterior covariance of parameters + placed nuisance, updated touch by touch.

    L (n, r) workspace factor; base (n, n) the parameters' information before these touches
    (the prior ``diag(prior_sd^-2)``, or what the rest of a design already knows); criterion
    "i" or "d".
    Placements are added with their nuisance size k and fixed rows (calibrated lengths);
    touches are (placement index, candidate index) pairs.
    """

    def __init__(self, L: np.ndarray, base: np.ndarray, criterion: str = "i"):
        if criterion not in ("i", "d"):
            raise ValueError(f"criterion: expected 'i' or 'd', got {criterion!r}")
        self.L, self.n, self.criterion = L, len(base), criterion
        self.base = np.asarray(base, float)  # (n, n) parameter information before touches
        self.placements: list = []
        self.offsets: list[int] = []
        self.touches: list[tuple[int, int]] = []
        self.refresh()

    # ------------------------------------------------------------------ structure
    @property
    def dim(self) -> int:
        return self.n + sum(p.k for p in self.placements)

    def cols(self, i: int) -> np.ndarray:
        return np.r_[0: self.n, self.offsets[i]: self.offsets[i] + self.placements[i].k]

    def information(self) -> np.ndarray:
        F = np.diag(np.concatenate([np.zeros(self.n)] + [
            np.full(p.k, PRIOR_NUISANCE_MM**-2.0) for p in self.placements]))
        F[: self.n, : self.n] = self.base
        for i, p in enumerate(self.placements):
            c = self.cols(i)
            F[np.ix_(c, c)] += p.fixed.T @ p.fixed
        for i, j in self.touches:
            c, g = self.cols(i), self.placements[i].rows[j]
            F[np.ix_(c, c)] += g.T @ g
        return F

    def refresh(self) -> None:
        """Recompute Sigma from the information (after structural changes; for accuracy)."""
        self.S = np.linalg.inv(self.information())
        self.S = (self.S + self.S.T) / 2

    def add_placement(self, p) -> int:
        self.offsets.append(self.dim)
        self.placements.append(p)
        self.refresh()
        return len(self.placements) - 1

    def remove_placement(self, i: int) -> list[tuple[int, int]]:
        """Drop placement i and its touches; returns the dropped touches."""
        gone = [t for t in self.touches if t[0] == i]
        self.touches = [(a - (a > i), j) for a, j in self.touches if a != i]
        del self.placements[i]
        self.offsets = []
        off = self.n
        for p in self.placements:
            self.offsets.append(off)
            off += p.k
        self.refresh()
        return gone

    # ------------------------------------------------------------------ criterion
    def phi(self) -> float:
        K = self._K()
        if self.criterion == "i":
            return float(np.trace(K))
        return float(np.linalg.slogdet(K)[1])

    def predicted_um(self) -> float:
        """sqrt of the I-criterion: predicted RMS aligned held-out error [um] (parameters)."""
        return float(np.sqrt(max(np.trace(self._K()), 0.0)) * 1e6)

    def gains(self, i: int, sign: int = 1) -> np.ndarray:
        """Change of phi when each candidate touch of placement i is added (sign +1) or
        removed (-1), each on its own: (C,)."""
        c = self.cols(i)
        G = self.placements[i].rows
        Sl = self.S[np.ix_(c, c)]
        if G.shape[1] == 1:  # one residual per touch: Sherman-Morrison
            g = G[:, 0]
            T = g @ Sl
            den = 1 + sign * np.einsum("cj,cj->c", T, g)
            W = T[:, : self.n] @ self.L
            if self.criterion == "i":
                return -sign * np.einsum("cr,cr->c", W, W) / den
            inner = np.einsum("cr,cr->c", W, np.linalg.solve(self._K(), W.T).T)
            return np.log(np.maximum(1 - sign * inner / den, 1e-300))
        T = G @ Sl  # (C, b, dl)
        W = T[..., : self.n] @ self.L  # (C, b, r)
        b = G.shape[1]
        Cm = np.eye(b) + sign * np.einsum("cbj,cej->cbe", T, G)
        if self.criterion == "i":
            return -sign * np.einsum("cbr,cbr->c", W, np.linalg.solve(Cm, W))
        r = W.shape[2]
        KW = np.linalg.solve(self._K(), W.reshape(-1, r).T).T.reshape(W.shape)  # K^-1 w
        inner = np.einsum("cbr,cer->cbe", W, KW)
        return np.linalg.slogdet(np.eye(b) - sign * np.linalg.solve(Cm, inner))[1]

    def _K(self) -> np.ndarray:
        return self.L.T @ self.S[: self.n, : self.n] @ self.L

    def update(self, i: int, j: int, sign: int = 1) -> None:
        """Add (+1) or remove (-1) the rows of touch j of placement i in Sigma (Woodbury)."""
        c, G = self.cols(i), self.placements[i].rows[j]
        SG = self.S[:, c] @ G.T  # (d, b)
        Cm = np.eye(len(G)) + sign * G @ SG[c]
        self.S = self.S - sign * SG @ np.linalg.solve(Cm, SG.T)

    def add(self, i: int, j: int) -> None:
        self.update(i, j, +1)
        self.touches.append((i, j))

    def copy(self) -> Design:
        new = object.__new__(Design)
        new.__dict__.update(self.__dict__)
        new.placements, new.offsets = list(self.placements), list(self.offsets)
        new.touches, new.S = list(self.touches), self.S.copy()
        return new

    def marginal(self) -> np.ndarray:
        """(n, n) information the design holds on the parameters (nuisance marginalised)."""
        return np.linalg.inv(self.S[: self.n, : self.n])

    def remove(self, pos: int) -> tuple[int, int]:
        i, j = self.touches.pop(pos)
        self.update(i, j, -1)
        return i, j


def approximate_optimum(D: Design, n: int, iterations: int = 300) -> tuple[float, float]:
    """The I-optimal *approximate* design on D's placements: weights over all their candidate
    touches summing to ``n`` (Frank-Wolfe, Kiefer-Wolfowitz equivalence). Returns (best
    criterion found, lower bound from the duality gap) [m^2]: no exact n-touch design on these
    placements does better than the bound; ``bound / D.phi()`` is a lower bound of D's
    efficiency. The I-criterion only."""
    blocks = [(p.rows, D.cols(i)) for i, p in enumerate(D.placements)]
    w = [np.full(len(G), n / sum(len(g) for g, _ in blocks)) for G, _ in blocks]
    F0 = Design(D.L, D.base, "i")
    F0.placements, F0.offsets = D.placements, D.offsets
    F0.touches = []
    base = F0.information()
    data = np.zeros_like(base)
    for (G, c), wb in zip(blocks, w, strict=True):
        data[np.ix_(c, c)] += np.einsum("k,kbi,kbj->ij", wb, G, G)
    best, bound = np.inf, 0.0
    for it in range(iterations):
        S = np.linalg.inv(base + data)
        phi = float(np.trace(D.L.T @ S[: D.n, : D.n] @ D.L))
        best = min(best, phi)
        grads = [-np.einsum("kbr,kbr->k", *(2 * [(G @ S[c, : D.n]) @ D.L])) for G, c in blocks]
        k = int(np.argmin([g.min() for g in grads]))
        j = int(np.argmin(grads[k]))
        gap = sum(g @ wb for g, wb in zip(grads, w, strict=True)) - n * grads[k][j]
        bound = max(bound, phi - gap)
        step = 2.0 / (it + 3)
        data *= 1 - step
        w = [(1 - step) * wb for wb in w]
        w[k][j] += step * n
        G, c = blocks[k]
        data[np.ix_(c, c)] += step * n * G[j].T @ G[j]
    return best, bound
