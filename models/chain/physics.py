"""The physical data of any serial arm the simulator needs: link tubes, materials, elasticity.

An arm file gives the kinematic chain (:class:`armcal.calib.kinematics.arm.ArmDescription`)
and, optionally, each link's mass and centre of mass. What makes the simulated arm bend is
not part of a URDF, MJCF or plain arm TOML; an armcal arm TOML may carry it in a
``[physical]`` table (ignored by the calibrator's reader)::

    [physical.materials.cfrp]          # materials (merged over the defaults below)
    youngs_modulus_gpa = 110.0
    shear_modulus_gpa = 5.0
    density_kg_m3 = 1600.0
    expansion_ppm_per_k = 0.5          # optional (thermal expansion)

    [physical.default]                 # every link not listed below (optional)
    material = "aluminium"
    outer_diameter_mm = 60.0
    inner_diameter_mm = 50.0

    [physical.links.j3]                # the link joint j3 moves, by joint name
    material = "cfrp"
    outer_diameter_mm = 50.0
    inner_diameter_mm = 44.0
    rigid = false                      # true: no bending hinges on this link
    elasticity_urad_per_nm = 0.0       # joint elasticity of j3 (revolute): turn per torque

Link ``j`` is the body joint ``j`` moves; as a beam it runs straight from joint ``j``'s origin
to joint ``j + 1``'s (the last: to the tool point), as in the calibrator's compliance term
(:mod:`armcal.calib.terms.compliance`). Without a ``[physical]`` table (any URDF or MJCF)
every link is :data:`DEFAULT_TUBE` (an aluminium tube Ø60/50 mm) and no joint is elastic;
docs/simulation.md lists these defaults. All values SI inside.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.inputs import decode_text, read_bytes
from armcal.calib.kinematics.arm import ArmDescription

from ..arm import LinkTube, Material
from ..arms import BUILTIN_ARMS, builtin_arm_file

_SUFFIXES = (".toml", ".urdf", ".xml", ".mjcf")

#: materials every arm knows (an arm's [physical.materials] may add or replace them)
DEFAULT_MATERIALS = {
    "cfrp": Material("cfrp", 110e9, 5e9, 1600.0, (0.15, 0.15, 0.15, 1.0), 0.5e-6),
    "aluminium": Material("aluminium", 70e9, 26e9, 2700.0, (0.75, 0.75, 0.78, 1.0), 23e-6),
    "steel": Material("steel", 200e9, 79e9, 7850.0, (0.6, 0.6, 0.65, 1.0), 11.5e-6),
}
#: a link's tube when the arm file says nothing: aluminium, outer/inner diameter [m]
DEFAULT_TUBE = ("aluminium", 0.060, 0.050)
_MATERIAL_KEYS = {"youngs_modulus_gpa", "shear_modulus_gpa", "density_kg_m3",
                  "expansion_ppm_per_k", "rgba"}
_LINK_KEYS = {"material", "outer_diameter_mm", "inner_diameter_mm", "rigid",
              "elasticity_urad_per_nm"}


@dataclass(frozen=True)
class LinkPhysics:
    """The link joint ``joint`` moves: its tube (None: rigid) and the joint's elasticity
    [rad/(N m)] (0: rigid; a revolute joint turns by elasticity x the torque about its axis
    beyond its encoder's reading)."""

    joint: str
    tube: LinkTube | None
    elasticity: float = 0.0


@dataclass(frozen=True, eq=False)
class ChainArm:
    """An arm file made simulatable: the chain, one :class:`LinkPhysics` per joint (chain
    order), the materials by name, and the name the scenario gave (built-in or path)."""

    name: str
    arm: ArmDescription
    links: tuple[LinkPhysics, ...]
    materials: dict

    def __post_init__(self):
        if tuple(lp.joint for lp in self.links) != self.arm.joint_names:
            raise ArmcalError(f"{self.arm.source}: physical data for joints "
                              f"{[lp.joint for lp in self.links]}, expected "
                              f"{list(self.arm.joint_names)}")

    @property
    def n_joints(self) -> int:
        return self.arm.n_joints

    def with_material(self, name: str) -> ChainArm:
        """Every tube of this arm made of material ``name`` (a scenario's override)."""
        m = self.materials[name]
        links = tuple(LinkPhysics(lp.joint, None if lp.tube is None else lp.tube.with_material(m),
                                  lp.elasticity) for lp in self.links)
        return ChainArm(self.name, self.arm, links, self.materials)


def arm_path(name: str | Path) -> Path:
    """The file an arm name means: a built-in name (models/data) or a path."""
    p = Path(name)
    if p.suffix.lower() in _SUFFIXES and p.is_file():
        return p
    builtin = builtin_arm_file(str(name)) if not p.suffix else None
    if builtin is not None:
        return builtin
    raise ArmcalError(f"arm {str(name)!r}: no such file and not a built-in arm; expected a "
                      f"URDF, MJCF or armcal TOML file or one of {', '.join(BUILTIN_ARMS)}")


def is_paper_arm_file(path: Path) -> bool:
    """True for the paper arm's data file format (``[[nominal.rpy]]`` and ``[joint_ranges]``,
    no ``[arm]``): the 1P3R simulator's own arm (:mod:`armcal.models.arm`)."""
    if path.suffix.lower() != ".toml":
        return False
    data = _toml(path)
    return "arm" not in data and "rpy" in data.get("nominal", {}) and "joint_ranges" in data


def _toml(path: Path) -> dict:
    try:
        return tomllib.loads(decode_text(read_bytes(path, "TOML"), str(path), "TOML"))
    except tomllib.TOMLDecodeError as e:
        raise ArmcalError(f"{path}: not valid TOML ({e})") from None


def _number(d: dict, key: str, where: str, lo: float = 0.0) -> float:
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < lo:
        raise ArmcalError(f"{where}.{key}: expected a number >= {lo:g}, got {v!r}")
    return float(v)


def _materials(table: object, where: str) -> dict:
    out = dict(DEFAULT_MATERIALS)
    if not isinstance(table, dict):
        raise ArmcalError(f"{where}: expected a table of materials")
    for name, d in table.items():
        w = f"{where}.{name}"
        if not isinstance(d, dict):
            raise ArmcalError(f"{w}: expected a table")
        bad = sorted(set(d) - _MATERIAL_KEYS)
        missing = sorted({"youngs_modulus_gpa", "shear_modulus_gpa", "density_kg_m3"} - set(d))
        if bad or missing:
            raise ArmcalError(f"{w}: unknown key(s) {bad} / missing key(s) {missing}; "
                              f"expected {sorted(_MATERIAL_KEYS)}")
        rgba = d.get("rgba", (0.5, 0.5, 0.5, 1.0))
        alpha = d.get("expansion_ppm_per_k")
        out[name] = Material(name, _number(d, "youngs_modulus_gpa", w) * 1e9,
                             _number(d, "shear_modulus_gpa", w) * 1e9,
                             _number(d, "density_kg_m3", w), tuple(float(x) for x in rgba),
                             None if alpha is None else float(alpha) * 1e-6)
    return out


def _link(joint: str, d: dict, default: tuple, materials: dict, where: str) -> LinkPhysics:
    """One link's physics from its table ``d`` over the ``default`` (material, od, id)."""
    if not isinstance(d, dict):
        raise ArmcalError(f"{where}: expected a table")
    bad = sorted(set(d) - _LINK_KEYS)
    if bad:
        raise ArmcalError(f"{where}: unknown key(s) {bad}; expected {sorted(_LINK_KEYS)}")
    mat = d.get("material", default[0])
    if mat not in materials:
        raise ArmcalError(f"{where}.material: expected one of {', '.join(materials)}, got "
                          f"{mat!r}")
    od = _number(d, "outer_diameter_mm", where) * 1e-3 if "outer_diameter_mm" in d \
        else default[1]
    idm = _number(d, "inner_diameter_mm", where) * 1e-3 if "inner_diameter_mm" in d \
        else default[2]
    rigid = d.get("rigid", False)
    if not isinstance(rigid, bool):
        raise ArmcalError(f"{where}.rigid: expected true or false, got {rigid!r}")
    el = _number(d, "elasticity_urad_per_nm", where) * 1e-6 \
        if "elasticity_urad_per_nm" in d else 0.0
    try:
        tube = None if rigid else LinkTube(joint, materials[mat], od, idm)
    except ArmcalError as e:
        raise ArmcalError(f"{where}: {e}") from None
    return LinkPhysics(joint, tube, el)


def physics_of(arm: ArmDescription, table: object | None) -> tuple[tuple, dict]:
    """(LinkPhysics per joint, materials) from an arm file's ``[physical]`` table (None:
    the defaults for every link)."""
    where = f"{arm.source}: physical"
    table = {} if table is None else table
    if not isinstance(table, dict):
        raise ArmcalError(f"{where}: expected a table")
    bad = sorted(set(table) - {"materials", "default", "links"})
    if bad:
        raise ArmcalError(f"{where}: unknown key(s) {bad}; expected materials, default, links")
    materials = _materials(table.get("materials", {}), f"{where}.materials")
    dflt = _link("default", table.get("default", {}), DEFAULT_TUBE, materials,
                 f"{where}.default")
    default = (DEFAULT_TUBE if dflt.tube is None else
               (dflt.tube.material.name, dflt.tube.outer_diameter, dflt.tube.inner_diameter))
    links_t = table.get("links", {})
    if not isinstance(links_t, dict):
        raise ArmcalError(f"{where}.links: expected tables [physical.links.<joint>]")
    unknown = sorted(set(links_t) - set(arm.joint_names))
    if unknown:
        raise ArmcalError(f"{where}.links: unknown joint(s) {unknown}; the arm's joints are "
                          f"{', '.join(arm.joint_names)}")
    base = {"rigid": True} if "default" in table and dflt.tube is None else {}
    links = tuple(_link(j, {**base, **links_t.get(j, {})}, default, materials,
                        f"{where}.links.{j}") for j in arm.joint_names)
    return links, materials


def load_chain_arm(name: str | Path, tool_link: str | None = None) -> ChainArm:
    """The arm ``name`` (built-in or a URDF / MJCF / armcal TOML path) with its physics."""
    from armcal.models.arms import load_arm

    path = arm_path(name)
    if is_paper_arm_file(path):
        raise ArmcalError(f"{path}: the paper's 1P3R arm is simulated by its own model "
                          "(scenario arm = \"paper_arm\")")
    arm = load_arm(name if builtin_arm_file(str(name)) else path, tool_link or None)
    table = _toml(path).get("physical") if path.suffix.lower() == ".toml" else None
    links, materials = physics_of(arm, table)
    return ChainArm(str(name), arm, links, materials)
