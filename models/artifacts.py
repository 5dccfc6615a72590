"""Artifacts as exact analytic geometry (for truth and collision checks) and trimesh meshes.

An :class:`ArtifactConfig` placement expands into labelled probe targets:

* ``sphere``: one sphere, label = name.
* ``ball_bar``: two spheres ``name.a``, ``name.b`` at ``centre -/+ length/2 * direction``,
  with the calibrated centre distance recorded as a length.
* ``ball_plate``: ``rows x cols`` spheres ``name.r{i}c{j}`` on a square grid of ``pitch``,
  ``stem_length`` above a plate whose top face is at ``centre``; every pair of neighbours in a
  row or column is a calibrated length.
* ``cone``: a conical seat; label = name; all touches put the ball centre at ``centre``
  (a fixed-point artifact: single-point articulation test).
* ``socket_pair``: two conical seats ``name.a``, ``name.b`` at ``centre -/+ length/2 *
  direction`` (a ball-in-socket tool such as MUKCa's), their distance a calibrated length.

All SI inside. Obstacles are spheres, capsules and the table half-space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.calib.errors import ArmcalError

from . import meshes


@dataclass(frozen=True)
class SphereTarget:
    label: str
    centre: np.ndarray  # (3,) [m]
    radius: float  # artifact sphere radius [m]
    plan: str
    n_points: int
    pole: np.ndarray  # (3,) unit
    cap: float  # [rad]
    placement: str


@dataclass(frozen=True)
class PointTarget:
    label: str
    point: np.ndarray  # (3,) ball-centre position when seated [m]
    axis: np.ndarray  # (3,) unit, out of the seat
    half_angle: float  # [rad]
    n_points: int
    placement: str


@dataclass(frozen=True)
class Obstacles:
    """spheres (S, 4) = centre, radius; capsules (C, 7) = a, b, radius; table z [m]."""

    spheres: np.ndarray
    capsules: np.ndarray
    table_z: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) of points (..., 3) to the nearest obstacle surface [m]."""
        d = points[..., 2] - self.table_z
        p = points[..., None, :]
        if len(self.spheres):
            ds = np.sqrt(np.sum((p - self.spheres[:, :3]) ** 2, axis=-1)) - self.spheres[:, 3]
            d = np.minimum(d, ds.min(axis=-1))
        if len(self.capsules):
            a, ab, r = (
                self.capsules[:, :3],
                self.capsules[:, 3:6] - self.capsules[:, :3],
                self.capsules[:, 6],
            )
            t = np.clip(np.sum((p - a) * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
            off = p - a - t[..., None] * ab
            dc = np.sqrt(np.sum(off * off, axis=-1)) - r
            d = np.minimum(d, dc.min(axis=-1))
        return d


@dataclass(frozen=True)
class Layout:
    """Every placement expanded: sphere and point targets, lengths, obstacles, meshes."""

    spheres: tuple[SphereTarget, ...]
    points: tuple[PointTarget, ...]
    lengths: tuple[tuple[str, str, float], ...]
    obstacles: Obstacles
    parts: tuple  # (name, kind, params) for visuals: ("sphere", c, r) / ("rod", a, b, r)

    def meshes(self):
        """trimesh meshes {name: mesh} of every artifact part (visualisation)."""
        out = {}
        for name, kind, *p in self.parts:
            if kind == "sphere":
                out[name] = meshes.sphere_mesh(*p)
            elif kind == "rod":
                out[name] = meshes.rod_mesh(*p)
            elif kind == "box":
                out[name] = meshes.box_mesh(*p)
            elif kind == "cone":
                out[name] = meshes.cone_seat_mesh(*p)
        return out


def _unit(v, where) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise ArmcalError(f"{where}: expected a non-zero direction, got {list(v)}")
    return v / n


def layout(artifacts, ball_radius: float, table_z: float, source: str = "scenario") -> Layout:
    """Expand :class:`armcal.scenarios.schema.ArtifactConfig` placements (SI geometry)."""
    b = _LayoutBuilder(ball_radius, table_z)
    add = {"sphere": b.sphere_artifact, "ball_bar": b.ball_bar, "ball_plate": b.ball_plate,
           "cone": b.cone, "socket_pair": b.socket_pair}
    for i, a in enumerate(artifacts):
        add[a.type](a, f"{source}: artifacts[{i}] ({a.name})")
    return b.finish(source)


class _LayoutBuilder:
    """Collects targets, lengths, obstacles and visual parts while placements are expanded."""

    def __init__(self, ball_radius: float, table_z: float):
        self.ball_radius, self.table_z = ball_radius, table_z
        self.spheres, self.points, self.lengths = [], [], []
        self.obs_s, self.obs_c, self.parts = [], [], []

    def _rod(self, name, a, b, radius, obstacle=True):
        if obstacle:
            self.obs_c.append([*a, *b, radius])
        self.parts.append((name, "rod", a, b, radius))

    def _stem_foot(self, c):
        return np.array([c[0], c[1], self.table_z])

    def sphere(self, a, label, centre, where, with_stem=True) -> None:
        """One sphere target of placement ``a`` (its plan, cap, pole and stem)."""
        r = a.radius_mm * 1e-3
        if centre[2] - r <= self.table_z:
            raise ArmcalError(
                f"{where}: sphere {label} is below the table (table_z_mm = {self.table_z * 1e3})")
        pole = _unit(a.pole, f"{where}.pole")
        self.spheres.append(SphereTarget(label, centre, r, a.plan, a.n_points, pole,
                                         np.radians(a.cap_deg), a.name))
        self.obs_s.append([*centre, r])
        self.parts.append((label, "sphere", centre, r))
        stem_r = a.stem_diameter_mm * 0.5e-3
        if with_stem and stem_r > 0:
            self._rod(f"{label}.stem", centre - [0, 0, r], self._stem_foot(centre), stem_r)

    def sphere_artifact(self, a, where) -> None:
        self.sphere(a, a.name, np.asarray(a.center_mm, float) * 1e-3, where)

    def ball_bar(self, a, where) -> None:
        """Two spheres ``name.a``/``name.b`` on a bar, their distance a calibrated length."""
        c = np.asarray(a.center_mm, float) * 1e-3
        r = a.radius_mm * 1e-3
        u = _unit(a.direction, f"{where}.direction")
        half = a.length_mm * 0.5e-3
        ca, cb = c - half * u, c + half * u
        self.sphere(a, f"{a.name}.a", ca, where, with_stem=False)
        self.sphere(a, f"{a.name}.b", cb, where, with_stem=False)
        self.lengths.append((f"{a.name}.a", f"{a.name}.b", 2 * half))
        br = a.bar_diameter_mm * 0.5e-3
        if br > 0:
            self._rod(f"{a.name}.bar", ca + r * u, cb - r * u, br)
        stem_r = a.stem_diameter_mm * 0.5e-3
        if stem_r > 0:
            self._rod(f"{a.name}.stem", c - [0, 0, br], self._stem_foot(c), stem_r)

    def ball_plate(self, a, where) -> None:
        """rows x cols spheres on stems above a plate; neighbours are calibrated lengths."""
        c = np.asarray(a.center_mm, float) * 1e-3
        r = a.radius_mm * 1e-3
        pitch, h = a.pitch_mm * 1e-3, a.stem_length_mm * 1e-3
        stem_r = a.stem_diameter_mm * 0.5e-3
        grid = {}
        for ir in range(a.rows):
            for jc in range(a.cols):
                x = c + [(jc - (a.cols - 1) / 2) * pitch, (ir - (a.rows - 1) / 2) * pitch, h + r]
                lab = grid[ir, jc] = f"{a.name}.r{ir}c{jc}"
                self.sphere(a, lab, x, where, with_stem=False)
                if stem_r > 0 and h > 0:
                    self.obs_c.append([*(x - [0, 0, r]), *c[:2], c[2], stem_r])
                    self.parts.append((f"{lab}.stem", "rod", x - [0, 0, r], c, stem_r))
        for (ir, jc), lab in grid.items():
            for nb in ((ir, jc + 1), (ir + 1, jc)):
                if nb in grid:
                    self.lengths.append((lab, grid[nb], pitch))
        self._plate(a, c, pitch, stem_r)

    def _plate(self, a, c, pitch, stem_r) -> None:
        """The plate (a box visual; obstacles: a row of capsules along x) and its stem."""
        t = a.plate_thickness_mm * 1e-3
        half = np.array([a.cols * pitch / 2, a.rows * pitch / 2, t / 2])
        box_c = c - [0, 0, t / 2]
        self.parts.append((f"{a.name}.plate", "box", box_c, half))
        n = max(a.rows * 2, 2)
        for k in range(n):
            y = box_c[1] - half[1] + (k + 0.5) * 2 * half[1] / n
            self.obs_c.append([box_c[0] - half[0], y, box_c[2], box_c[0] + half[0], y, box_c[2],
                               max(t / 2, half[1] / n)])
        if stem_r > 0:
            self.obs_c.append([*(c - [0, 0, t]), c[0], c[1], self.table_z, stem_r])

    def cone(self, a, where) -> None:
        """A conical seat: every touch puts the ball centre at ``center_mm``."""
        self.seat(a, a.name, np.asarray(a.center_mm, float) * 1e-3, where)

    def socket_pair(self, a, where) -> None:
        """Two seats ``name.a``/``name.b`` ``length_mm`` apart, a calibrated length."""
        c = np.asarray(a.center_mm, float) * 1e-3
        u = _unit(a.direction, f"{where}.direction")
        half = a.length_mm * 0.5e-3
        self.seat(a, f"{a.name}.a", c - half * u, where)
        self.seat(a, f"{a.name}.b", c + half * u, where)
        self.lengths.append((f"{a.name}.a", f"{a.name}.b", 2 * half))

    def seat(self, a, label, c, where) -> None:
        """One conical seat of placement ``a`` at ``c`` (3,) [m]: target, obstacles, visual."""
        pole = _unit(a.pole, f"{where}.pole")
        half_angle = np.radians(a.half_angle_deg)
        self.points.append(PointTarget(label, c, pole, half_angle, a.n_points, a.name))
        rc = 0.025
        top = c - 0.6 * self.ball_radius * pole
        self.obs_c.append([*(top - rc * pole), *(top - (rc + 0.04) * pole), rc])
        self.parts.append((label, "cone", c, pole, half_angle, self.ball_radius, 2 * rc))
        stem_r = a.stem_diameter_mm * 0.5e-3
        if stem_r > 0:
            self._rod(f"{label}.stem", top - 0.065 * pole, self._stem_foot(c), stem_r)

    def finish(self, source: str) -> Layout:
        labels = [s.label for s in self.spheres] + [p.label for p in self.points]
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup:
            raise ArmcalError(f"{source}: artifacts: duplicate label(s) {', '.join(dup)}")
        obstacles = Obstacles(np.array(self.obs_s, float).reshape(-1, 4),
                              np.array(self.obs_c, float).reshape(-1, 7), float(self.table_z))
        return Layout(tuple(self.spheres), tuple(self.points), tuple(self.lengths), obstacles,
                      tuple(self.parts))
