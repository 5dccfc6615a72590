"""Temperature: the links expand along their length, and the temperature drifts in a session.

Link i (0..N; link 0 is the base offset and the column's travel, link i >= 1 the body moved by
joint i) has an expansion coefficient ``alpha_i`` [1/K]. At a temperature ``dT`` above the
reference of the nominal geometry every length of link i is ``(1 + alpha_i dT)`` times its
reference value: the offsets of the bodies it carries (the next joint's origin, its
compliance stations, the probe), and for a prismatic link its travel per scale reading. The
temperature at a touch with time stamp ``t`` [s] is ``dT(t) = offset + rate (t - t_mean)``:
``offset`` is the session's mean temperature (where held-out points are taken), ``rate``
[K/s] its drift, ``t_mean`` the session's mean time stamp. Time stamps follow the touch plan:
``touch_seconds`` per touch and ``placement_seconds`` more whenever a new placement starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ThermalDrift:
    """alphas: (N+1,) expansion per link [1/K]; offset [K]; rate [K/s]."""

    alphas: np.ndarray
    offset: float = 0.0
    rate: float = 0.0

    def __post_init__(self):
        a = np.array(self.alphas, dtype=float)
        if a.ndim != 1:
            raise ValueError(f"alphas must be a (N+1,) array, got {self.alphas!r}")
        a.setflags(write=False)
        object.__setattr__(self, "alphas", a)

    def delta_t(self, times: np.ndarray) -> np.ndarray:
        """Temperatures above the reference [K] at the time stamps ``times`` (T,) [s] of a
        session (their mean is the session's mean time)."""
        t = np.asarray(times, dtype=float)
        return self.offset + self.rate * (t - t.mean()) if len(t) else t

    def scales(self, dt: float) -> np.ndarray:
        """(N+1,) length factors of the links at ``dt`` [K] above the reference."""
        return 1.0 + self.alphas * dt


def time_stamps(placements: np.ndarray, touch_seconds: float,
                placement_seconds: float) -> np.ndarray:
    """Time stamps [s] (T,) of consecutive touches whose placement indices are ``placements``
    (T,): ``touch_seconds`` per touch, plus ``placement_seconds`` at every change of
    placement (the first touch at t = 0)."""
    p = np.asarray(placements)
    if not len(p):
        return np.zeros(0)
    changes = np.concatenate([[0], np.cumsum(p[1:] != p[:-1])])
    return touch_seconds * np.arange(len(p)) + placement_seconds * changes
