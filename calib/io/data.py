"""The touches of a probing run: artifact labels and joint readings (SI)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ArmcalError


@dataclass(frozen=True)
class ProbeData:
    """Touches: ``labels`` (N,) artifact labels, ``joints`` (N, n_joints) SI ([m] for a
    prismatic joint, [rad] for a revolute one; the 1P3R arm: d0, theta1..3).

    Optional per touch: ``sigma`` (N,) [m], the standard deviation of the touch's
    residual(s) (weights 1 / sigma); ``measured`` (N, 3) [m], the probe position an external
    instrument measured in its own frame (NaN on rows that are not external measurements);
    ``time_s`` (N,) [s], each touch's time stamp (finite, >= 0; any epoch: only differences
    are used, by the drift diagnostics), None when unknown.
    """

    labels: np.ndarray
    joints: np.ndarray
    source: str = "<memory>"
    sigma: np.ndarray | None = None
    measured: np.ndarray | None = None
    time_s: np.ndarray | None = None

    def __post_init__(self):
        j = np.asarray(self.joints, dtype=float)
        if j.ndim != 2 or j.shape[1] < 1:
            raise ArmcalError(f"{self.source}: joints must have shape (N, n_joints), got "
                              f"{j.shape}")
        self._optional(len(j))
        if len(self.labels) != len(j):
            raise ArmcalError(f"{self.source}: {len(self.labels)} labels for {len(j)} rows")
        if not np.all(np.isfinite(j)):
            raise ArmcalError(f"{self.source}: joint values must be finite")
        j.setflags(write=False)
        lab = np.asarray(self.labels, dtype=object)
        object.__setattr__(self, "joints", j)
        object.__setattr__(self, "labels", lab)

    def _optional(self, n: int) -> None:
        if self.sigma is not None:
            s = np.array(self.sigma, dtype=float).reshape(-1)
            if s.shape != (n,) or not np.all(np.isfinite(s) & (s > 0)):
                raise ArmcalError(f"{self.source}: sigma: expected {n} finite values > 0")
            s.setflags(write=False)
            object.__setattr__(self, "sigma", s)
        if self.measured is not None:
            m = np.array(self.measured, dtype=float)
            if m.shape != (n, 3):
                raise ArmcalError(f"{self.source}: measured: expected shape ({n}, 3)")
            m.setflags(write=False)
            object.__setattr__(self, "measured", m)
        if self.time_s is not None:
            t = np.array(self.time_s, dtype=float).reshape(-1)
            if t.shape != (n,) or not np.all(np.isfinite(t) & (t >= 0)):
                raise ArmcalError(f"{self.source}: time_s: expected {n} finite values >= 0")
            t.setflags(write=False)
            object.__setattr__(self, "time_s", t)

    @property
    def n_joints(self) -> int:
        return self.joints.shape[1]

    def __len__(self) -> int:
        return len(self.joints)

    def subset(self, rows: np.ndarray, source: str | None = None) -> ProbeData:
        """The touches selected by ``rows`` (a boolean mask or indices), with their optional
        columns."""
        def pick(x):
            return None if x is None else x[rows]

        return ProbeData(self.labels[rows], self.joints[rows],
                         self.source if source is None else source, pick(self.sigma),
                         pick(self.measured), pick(self.time_s))

    def label_names(self) -> list[str]:
        """Labels in order of first appearance."""
        return list(dict.fromkeys(self.labels.tolist()))
