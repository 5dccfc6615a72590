"""Joint play (backlash / hysteresis): what an encoder reads depends on how the joint got there.

Per joint j, the encoder reads a shaft coupled to the link through a play of full width
``h_j`` (bearing clearance, torsional wind-up against friction). Along a path of link values
``x(s)`` the shaft value ``y`` follows the play (Prandtl) operator::

    y <- min(max(y, x - h/2), x + h/2)

at every waypoint: the shaft stays put until the link has moved it by half the play, then it
is dragged along. After a move in the + direction by more than ``h`` the shaft lags by
``h/2``, after a move in the - direction it leads by ``h/2``: two opposite approaches to the
same link value read ``h`` apart. The encoder reads the shaft, so the reading's input is the
link value plus the offset ``y - x`` (which this module returns). A session starts with the
shaft centred (offset 0). Joints are columns of (..., J) arrays, SI units ([m], [rad]).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointPlay:
    """widths: (J,) full play per joint [SI]; approach: distance [m] the probe travels along
    the surface normal into (and out of) each touch."""

    widths: np.ndarray
    approach: float = 0.002

    def __post_init__(self):
        w = np.array(self.widths, dtype=float)
        if w.ndim != 1 or np.any(w < 0):
            raise ValueError(f"play widths must be a (J,) array >= 0, got {self.widths!r}")
        w.setflags(write=False)
        object.__setattr__(self, "widths", w)

    @property
    def active(self) -> bool:
        return bool(np.any(self.widths > 0))

    def offsets(self, paths: list[np.ndarray]) -> np.ndarray:
        """Shaft-minus-link offsets (T, J) at the end of each of T consecutive moves.

        ``paths[t]`` (W_t, J): the waypoints of move t, its last row the link values of touch
        t (the waypoints: where the previous touch retracted to, where this one starts its
        approach, the touch). The play state carries over from move to move."""
        half = 0.5 * self.widths
        out = np.zeros((len(paths), len(half)))
        y = None
        for t, path in enumerate(paths):
            path = np.atleast_2d(np.asarray(path, dtype=float))
            if y is None:
                y = path[0].copy()
            for x in path:
                y = np.minimum(np.maximum(y, x - half), x + half)
            out[t] = y - path[-1]
        return out


def touch_paths(joints: np.ndarray, approach: np.ndarray, distance: float) -> list[np.ndarray]:
    """Waypoints (list of (W, J)) of the moves into consecutive touches.

    joints (T, J): link values at the touches; approach (T, J): joint change per metre of
    probe travel along the inward normal at each touch (zero for joints that do not take part
    in the approach). Move t: the previous touch's retract point (its joints minus
    ``distance`` x its approach), this touch's start of approach, the touch."""
    q = np.asarray(joints, dtype=float)
    a = np.asarray(approach, dtype=float) * distance
    paths = []
    for t in range(len(q)):
        start = q[t] - a[t]
        if t == 0:
            paths.append(np.stack([start, q[t]]))
        else:
            paths.append(np.stack([q[t - 1] - a[t - 1], start, q[t]]))
    return paths
