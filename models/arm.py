"""The arm's physical data: link tubes, materials, housings (from ``models/data/*.toml``).

All values SI. Link i (1..3) is the translation of RPY frame i: it runs from joint i's axis to
the origin of frame i; its length is ``|d_i|`` of the (true) RPY parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from armcal.calib.errors import ArmcalError

from .nominal import DATA, _load, joint_ranges, nominal_parameters


@dataclass(frozen=True)
class Material:
    name: str
    youngs_modulus: float  # [Pa]
    shear_modulus: float  # [Pa]
    density: float  # [kg/m^3]
    rgba: tuple[float, float, float, float]
    expansion: float | None = None  # linear thermal expansion [1/K] (None: not given)


@dataclass(frozen=True)
class LinkTube:
    """A thin-walled tube: outer/inner diameter [m] and its material."""

    name: str
    material: Material
    outer_diameter: float
    inner_diameter: float

    def __post_init__(self):
        if not 0 <= self.inner_diameter < self.outer_diameter:
            raise ArmcalError(f"link {self.name}: expected 0 <= inner < outer diameter")

    @property
    def area(self) -> float:
        return np.pi / 4 * (self.outer_diameter**2 - self.inner_diameter**2)

    @property
    def second_moment(self) -> float:
        """Area second moment I [m^4] (bending)."""
        return np.pi / 64 * (self.outer_diameter**4 - self.inner_diameter**4)

    @property
    def polar_moment(self) -> float:
        """Torsion constant J = 2 I [m^4] of a circular tube."""
        return 2 * self.second_moment

    def with_material(self, material: Material) -> LinkTube:
        return LinkTube(self.name, material, self.outer_diameter, self.inner_diameter)


@dataclass(frozen=True)
class ArmData:
    """Nominal RPY geometry plus the physical data the simulator needs (SI)."""

    name: str
    nominal_rpy: np.ndarray  # (24,)
    joint_ranges: np.ndarray  # (4, 2)
    links: tuple[LinkTube, LinkTube, LinkTube]
    materials: dict
    housing_masses: np.ndarray  # (4,) [kg]: carriage, joint 2, joint 3, probe head
    housing_diameters: np.ndarray  # (4,) [m]
    column_diameter: float
    column_z: tuple[float, float]  # base and top height of the column [m]


def _path(name: str | Path) -> Path:
    p = Path(name)
    if p.suffix == ".toml" and p.exists():
        return p
    q = DATA / f"{name}.toml"
    if not q.exists():
        known = ", ".join(sorted(x.stem for x in DATA.glob("*.toml")))
        raise ArmcalError(f"arm data {name!r} not found; expected one of: {known}")
    return q


@lru_cache(maxsize=8)
def load_arm(name: str = "paper_arm") -> ArmData:
    """Arm data by name (a file in ``models/data``) or path."""
    path = _path(name)
    d = _load(str(path))
    where = str(path)
    try:
        materials = {
            k: Material(
                k,
                v["youngs_modulus_gpa"] * 1e9,
                v["shear_modulus_gpa"] * 1e9,
                v["density_kg_m3"],
                tuple(v.get("rgba", (0.5, 0.5, 0.5, 1.0))),
            )
            for k, v in d["materials"].items()
        }
        links = tuple(
            LinkTube(
                x["name"],
                materials[x["material"]],
                x["outer_diameter_mm"] * 1e-3,
                x["inner_diameter_mm"] * 1e-3,
            )
            for x in d["links"]
        )
        h = d["housings"]
        col = d["column"]
        arm = ArmData(
            name=d.get("name", path.stem),
            nominal_rpy=nominal_parameters("rpy", path),
            joint_ranges=joint_ranges(path),
            links=links,
            materials=materials,
            housing_masses=np.array(h["mass_kg"], dtype=float),
            housing_diameters=np.array(h["diameter_mm"], dtype=float) * 1e-3,
            column_diameter=col["outer_diameter_mm"] * 1e-3,
            column_z=(col["base_z_mm"] * 1e-3, col["top_z_mm"] * 1e-3),
        )
    except KeyError as e:
        raise ArmcalError(f"{where}: missing key {e.args[0]!r}") from None
    except (TypeError, ValueError, AttributeError) as e:  # a value of the wrong kind
        raise ArmcalError(f"{where}: unexpected value ({e})") from None
    if len(arm.links) != 3 or arm.housing_masses.shape != (4,):
        raise ArmcalError(f"{where}: expected 3 [[links]] and 4 housing masses")
    return arm
