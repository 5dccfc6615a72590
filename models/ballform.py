"""Probe-ball form error: the ball is not a sphere.

The ball's radius in the direction ``v`` (unit vector in the frame of the probe site, which
turns with the stylus) is ``r0 + dr(v)`` with::

    dr(v) = sum_{l in degrees} sum_{m=-l..l} c_lm Y_lm(v)

``Y_lm`` the real, orthonormal spherical harmonics (integral of Y^2 over the sphere = 1).
Degree 0 would change the radius and degree 1 shift the centre -- both are geometry the
calibration fits -- so degrees start at 2. With independent ``c_lm ~ N(0, s^2)`` the expected
mean of ``dr^2`` over the sphere is ``s^2 sum_l (2l + 1) / (4 pi)``; :func:`draw_ball_form`
chooses ``s`` so that its square root is the requested RMS.

Touching a sphere: the contact point lies on the ball at ``-n`` (n the artifact's outward
normal there), so the ball centre sits at ``c + (R + r0 + dr(v)) n`` with ``v`` = ``-n``
in the ball's frame. In a cone seat the ball rests on a circle of contacts; its centre moves
by the least-squares solution of ``n_k . shift = dr(v_k)`` over that circle (n_k the seat's
normals towards the ball), to first order in the form error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.calib.linalg.spherical import real_harmonics

#: contact points sampled on a cone seat's contact circle
CONE_CONTACTS = 24

__all__ = ["BallForm", "CONE_CONTACTS", "draw_ball_form", "real_harmonics"]


@dataclass(frozen=True)
class BallForm:
    """degrees: spherical-harmonic degrees; coefficients: (M,) c_lm [m]."""

    degrees: tuple[int, ...]
    coefficients: np.ndarray

    def radius_error(self, v: np.ndarray) -> np.ndarray:
        """dr [m] (...,) in the ball-frame directions ``v`` (..., 3) (normalised here)."""
        v = np.asarray(v, dtype=float)
        v = v / np.linalg.norm(v, axis=-1, keepdims=True)
        return real_harmonics(v, self.degrees) @ self.coefficients

    def sphere_shift(self, rotation: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """(3,) [m] move of the ball centre, base frame, touching a sphere whose outward
        normal at the contact is ``normal`` (3,), the ball's frame turned by ``rotation``
        (3, 3) (columns: the ball frame's axes in the base frame)."""
        n = np.asarray(normal, dtype=float)
        return float(self.radius_error(rotation.T @ -n)) * n

    def seat_shift(self, rotation: np.ndarray, axis: np.ndarray, half_angle: float) -> np.ndarray:
        """(3,) [m] move of the ball centre, base frame, resting in a cone seat of outward
        ``axis`` (3,) and ``half_angle`` [rad]: least squares over the contact circle."""
        a = np.asarray(axis, dtype=float)
        a = a / np.linalg.norm(a)
        e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        psi = 2 * np.pi * np.arange(CONE_CONTACTS) / CONE_CONTACTS
        radial = np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * e2
        # seat normals towards the ball: away from the axis' wall, up the seat
        normals = -np.cos(half_angle) * radial + np.sin(half_angle) * a
        dr = self.radius_error(-normals @ rotation)  # contact directions in the ball frame
        return np.linalg.lstsq(normals, dr, rcond=None)[0]


def draw_ball_form(rms: float, degrees, rng: np.random.Generator) -> BallForm:
    """A random ball form of expected RMS ``rms`` [m] over the sphere (module docstring)."""
    degrees = tuple(int(d) for d in degrees)
    n = sum(2 * d + 1 for d in degrees)
    s = rms * np.sqrt(4 * np.pi / n)
    return BallForm(degrees, s * rng.standard_normal(n))
