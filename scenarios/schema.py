"""Scenario files: TOML -> frozen dataclasses, strictly validated.

A scenario says which arm is simulated (nominal data, injected errors, compliance, encoders,
probe) and which artifacts are probed where and how. Files use metrology units in the key
names (``*_mm``, ``*_deg``, ``*_arcsec``, ``*_ppm``, ``*_n``); the simulator converts them to SI
once. Unknown keys, wrong types and out-of-range values raise :class:`calib.ArmcalError` naming
the file and the key (``scenarios/rigid.toml: errors.angle_deg: expected a number in
[0, 1], got 3``).

Use :func:`load_scenario` for files and :func:`scenario_from_dict` for dictionaries built in
code (the suite runner overlays grid values on a base scenario); ``Scenario.to_dict()`` gives
back a dictionary that :func:`scenario_from_dict` accepts, and ``Scenario.content_hash()`` a
stable hash of what differs from the defaults (dataset keys, caching).

A :class:`Scenario` is frozen and is the one form a scenario takes from its file to the
simulator, the run's workers (pickled as it is) and the scorer: code reads its fields, never
a dictionary of it with defaults of its own.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path

import tomli_w

from armcal.calib.errors import ArmcalError, finite_number
from armcal.calib.io.inputs import read_text

SCENARIO_DIR = Path(__file__).resolve().parent


def _f(default, lo=None, hi=None, choices=None, length=None, doc="", required=False,
       keyed=False, optional=False):
    """A validated field: numeric range [lo, hi], allowed choices, tuple length; a required
    field must be given in the file (its default only serves code). ``keyed``: a tuple of
    tables written as one table per key (``[errors.joints.j3]``), the key in each entry's
    ``joint`` field. ``optional``: left out of ``Scenario.to_dict()`` while at its default (the
    keys of arm files: a paper-arm scenario keeps its dictionary, hash and datasets)."""
    return field(
        default=default,
        metadata={"lo": lo, "hi": hi, "choices": choices, "length": length, "doc": doc,
                  "required": required, "keyed": keyed, "optional": optional},
    )


# ------------------------------------------------------------------------------ sections
@dataclass(frozen=True)
class FrameError:
    """Explicit error of one RPY joint frame (added to the nominal parameters)."""

    alpha_deg: float = _f(0.0, -1.0, 1.0)
    beta_deg: float = _f(0.0, -1.0, 1.0)
    gamma_deg: float = _f(0.0, -1.0, 1.0)
    dx_mm: float = _f(0.0, -5.0, 5.0)
    dy_mm: float = _f(0.0, -5.0, 5.0)
    dz_mm: float = _f(0.0, -5.0, 5.0)


@dataclass(frozen=True)
class JointErrorConfig:
    """Explicit error of one joint of an arm read from a file (``[errors.joints.<joint>]``,
    keyed by joint name or index in chain order): its origin (URDF convention) moved by
    ``xyz_mm`` and turned by ``rpy_deg`` (added to roll, pitch, yaw), its zero offset
    (``zero_deg`` revolute, ``zero_mm`` prismatic) and a prismatic joint's scale error."""

    joint: str = _f("")
    xyz_mm: tuple[float, ...] = _f((0.0, 0.0, 0.0), -5.0, 5.0, length=(3, 3))
    rpy_deg: tuple[float, ...] = _f((0.0, 0.0, 0.0), -1.0, 1.0, length=(3, 3))
    zero_deg: float = _f(0.0, -1.0, 1.0)
    zero_mm: float = _f(0.0, -5.0, 5.0)
    scale_ppm: float = _f(0.0, -10000.0, 10000.0)


@dataclass(frozen=True)
class ErrorsConfig:
    """Injected geometric errors.

    ``mode = "random"``: every RPY frame parameter gets a draw of size ``angle_deg`` /
    ``length_mm`` (``distribution`` normal: standard deviation; uniform: half-width), joint
    zeros ``zero_deg`` / ``column_zero_mm``, column tilt (two components) ``column_tilt_deg``
    and column scale ``column_scale_ppm``. ``mode = "explicit"``: the values of ``frames``
    (four joint frames), ``zeros_deg``, ``column_zero_mm_value``, ``tilt_x_deg``,
    ``tilt_y_deg``, ``scale_ppm`` are used as given. ``mode = "none"``: the nominal arm.

    On an arm read from a file (``Scenario.arm`` not the paper arm) the random sizes apply to
    every joint: ``angle_deg`` to each origin's roll, pitch and yaw, ``length_mm`` to each
    origin's x, y, z and the tool point's, ``zero_deg`` / ``column_zero_mm`` to each revolute
    / prismatic joint's zero and ``column_scale_ppm`` to each prismatic joint's scale (no
    ``column_tilt_deg``: an axis' direction is its origin's); explicit errors are the
    ``joints`` tables (:class:`JointErrorConfig`) and ``tool_mm`` (``frames`` and
    ``zeros_deg`` are the paper arm's).
    """

    mode: str = _f("random", choices=("random", "explicit", "none"))
    distribution: str = _f("normal", choices=("normal", "uniform"))
    angle_deg: float = _f(0.0, 0.0, 1.0)
    length_mm: float = _f(0.0, 0.0, 5.0)
    zero_deg: float = _f(0.0, 0.0, 1.0)
    column_zero_mm: float = _f(0.0, 0.0, 5.0)
    column_tilt_deg: float = _f(0.0, 0.0, 1.0)
    column_scale_ppm: float = _f(0.0, 0.0, 10000.0)
    frames: tuple[FrameError, ...] = _f((), length=(0, 4))
    zeros_deg: tuple[float, ...] = _f((0.0, 0.0, 0.0), -1.0, 1.0, length=(3, 3))
    column_zero_mm_value: float = _f(0.0, -5.0, 5.0)
    tilt_x_deg: float = _f(0.0, -1.0, 1.0)
    tilt_y_deg: float = _f(0.0, -1.0, 1.0)
    scale_ppm: float = _f(0.0, -10000.0, 10000.0)
    joints: tuple[JointErrorConfig, ...] = _f((), length=(0, 64), keyed=True, optional=True,
                                              doc="arm files: per-joint explicit errors")
    tool_mm: tuple[float, ...] = _f((0.0, 0.0, 0.0), -5.0, 5.0, length=(3, 3), optional=True,
                                    doc="arm files: explicit error of the tool point")


@dataclass(frozen=True)
class JointComplianceConfig:
    """One link / joint of an arm read from a file (``[compliance.joints.<joint>]``, keyed by
    joint name or index): ``rigid`` keeps the link it moves from bending;
    ``elasticity_urad_per_nm`` replaces the arm file's joint elasticity (negative: the arm
    file's)."""

    joint: str = _f("")
    rigid: bool = _f(False)
    elasticity_urad_per_nm: float = _f(-1.0, -1.0, 1e6)


@dataclass(frozen=True)
class ComplianceConfig:
    """Link compliance (Gauss-pair bending hinges) and gravity.

    ``links`` (joint indices 1..3) are the paper arm's; on an arm read from a file every link
    with a tube bends and every joint with an elasticity turns (the arm file's
    ``[physical]`` data, models/chain/physics.py), except as its ``joints`` tables
    (:class:`JointComplianceConfig`) say; ``joint_elasticity = false`` turns every joint's
    elasticity off.
    """

    enabled: bool = _f(False)
    links: tuple[int, ...] = _f((1, 2, 3), 1, 3, length=(1, 3))
    torsion: bool = _f(False)
    axial: bool = _f(False)
    stiffness_scale: float = _f(1.0, 1e-3, 1e6, doc="multiplies every compliance stiffness")
    gravity_m_s2: float = _f(9.81, 0.0, 20.0)
    material: str = _f("", doc="override the links' material (a name in the arm data)")
    joint_elasticity: bool = _f(True, optional=True, doc="arm files: the joints' elasticity on")
    joints: tuple[JointComplianceConfig, ...] = _f((), length=(0, 64), keyed=True,
                                                   optional=True, doc="arm files: per link")


@dataclass(frozen=True)
class EncoderConfig:
    """Angle encoders of joints 1..3 and the column's linear scale.

    Graduation error: harmonics ``graduation_harmonics`` with amplitudes drawn (normal,
    standard deviation ``graduation_arcsec``) and random phases; eccentricity of a single
    read head: first harmonic of amplitude ``eccentricity_arcsec`` (random phase).
    """

    counts_per_rev: int = _f(2**20, 0, 2**31, doc="0 = no quantisation")
    read_noise_arcsec: float = _f(0.0, 0.0, 100.0)
    graduation_arcsec: float = _f(0.0, 0.0, 100.0)
    graduation_harmonics: tuple[int, ...] = _f((2, 3, 4), 1, 64, length=(0, 16))
    eccentricity_arcsec: float = _f(0.0, 0.0, 500.0)
    column_resolution_um: float = _f(0.1, 0.0, 100.0, doc="0 = no quantisation")
    column_noise_um: float = _f(0.0, 0.0, 100.0)


@dataclass(frozen=True)
class ProbeConfig:
    ball_radius_mm: float = _f(2.0, 0.25, 10.0)
    stylus_length_mm: float = _f(30.0, 1.0, 200.0)
    stylus_diameter_mm: float = _f(2.5, 0.1, 20.0)
    force_n: float = _f(0.0, 0.0, 50.0, doc="probing force along the surface normal")
    force_scatter: float = _f(
        0.0, 0.0, 1.0, doc="touch-to-touch sd of the force's magnitude, relative to force_n"
    )
    force_angle_scatter_deg: float = _f(
        0.0, 0.0, 45.0, doc="touch-to-touch sd of the force's tilt from the normal, per axis"
    )
    max_shank_angle_deg: float = _f(
        70.0, 1.0, 89.0, doc="largest angle between stylus (outward) and normal"
    )


@dataclass(frozen=True)
class PlannerConfig:
    """Choice of arm configurations over the redundancy (column height, elbow side)."""

    candidates: int = _f(24, 1, 1000, doc="column heights tried per touch")
    clearance_mm: float = _f(2.0, 0.0, 100.0)
    table_z_mm: float = _f(-300.0, -2000.0, 2000.0)
    column_margin_mm: float = _f(5.0, 0.0, 200.0, doc="keep d0 this far from its limits")
    joint_margin_deg: float = _f(2.0, 0.0, 45.0)


# ------------------------------------------- errors outside every model's span (docs/simulation.md)
# Each section is off by default and then left out of ``Scenario.to_dict()`` (so existing
# scenarios keep their dictionaries, hashes and datasets). Per-joint keys take one value
# (every joint of that kind) or one per joint in chain order (checked against the arm when the
# world is built); per-link keys likewise.
@dataclass(frozen=True)
class SpectrumConfig:
    """Encoder graduation *spectrum*: per angle encoder, random harmonics ``min_harmonic`` ..
    ``max_harmonic`` (two normal quadrature components each) whose standard deviation decays
    as ``k^-decay``, scaled so that the error curve's expected RMS over a revolution is
    ``rms_arcsec`` (one value for every revolute joint, or one per revolute joint). Drawn from
    its own random stream: adding it leaves the other draws unchanged."""

    rms_arcsec: tuple[float, ...] = _f((0.0,), 0.0, 100.0, length=(1, 64))
    min_harmonic: int = _f(2, 1, 256)
    max_harmonic: int = _f(32, 1, 256)
    decay: float = _f(1.0, 0.0, 4.0, doc="amplitude standard deviation ~ k^-decay")


@dataclass(frozen=True)
class BacklashConfig:
    """Joint hysteresis (play): the encoder reads a shaft coupled to the link through a play of
    full width ``revolute_arcsec`` (revolute joints) / ``prismatic_um`` (prismatic joints);
    the reading then depends on the direction from which the joint last approached. The motion
    into each touch is the previous touch's retract (``approach_mm`` along its normal), the
    move to the new touch, and its approach (``approach_mm`` along the inward normal)."""

    revolute_arcsec: tuple[float, ...] = _f((0.0,), 0.0, 3600.0, length=(1, 64))
    prismatic_um: tuple[float, ...] = _f((0.0,), 0.0, 1000.0, length=(1, 64))
    approach_mm: float = _f(2.0, 0.0, 100.0, doc="approach and retract along the normal")


@dataclass(frozen=True)
class MountConfig:
    """Column / base compliance: the column (with everything on it) tilts about the two
    horizontal axes ``pivot_height_mm`` above the column's foot (arm data) with a
    rotational stiffness ``tilt_stiffness_n_m_per_rad`` (one value: both axes; two: x, y;
    0 = rigid) under the moment of the arm's weight and the probe force."""

    tilt_stiffness_n_m_per_rad: tuple[float, ...] = _f((0.0,), 0.0, 1e12, length=(1, 2))
    pivot_height_mm: float = _f(0.0, -5000.0, 5000.0, doc="tilt axes above the column's foot")


@dataclass(frozen=True)
class ThermalConfig:
    """Temperature: every link expands by ``expansion_ppm_per_k`` x (T - T_ref) along its
    length (links 0..N: link 0 the base offset and the column's travel scale; empty: each
    link's material in the arm data and ``column_ppm_per_k`` for link 0; one value: every
    link). T - T_ref = ``offset_k`` + ``drift_k_per_h`` x (t - t_mean), t the touch's time
    stamp (``touch_seconds`` per touch, ``placement_seconds`` more per new placement),
    t_mean the session's mean time stamp. The held-out and ISO points are taken at
    ``offset_k`` (the session's mean temperature)."""

    enabled: bool = _f(False)
    expansion_ppm_per_k: tuple[float, ...] = _f((), -50.0, 100.0, length=(0, 65))
    column_ppm_per_k: float = _f(11.5, -50.0, 100.0, doc="link 0 when not listed (steel)")
    offset_k: float = _f(0.0, -50.0, 50.0)
    drift_k_per_h: float = _f(0.0, -50.0, 50.0)
    touch_seconds: float = _f(5.0, 0.0, 3600.0)
    placement_seconds: float = _f(60.0, 0.0, 36000.0)


@dataclass(frozen=True)
class BallFormConfig:
    """Probe-ball form error: the ball's radius varies with the direction in the stylus frame
    as a sum of real spherical harmonics of the given ``degrees`` (>= 2: degree 0 is the
    radius, degree 1 a shift of the centre, both geometry) with random coefficients whose
    expected RMS over the sphere is ``rms_um``."""

    rms_um: float = _f(0.0, 0.0, 100.0)
    degrees: tuple[int, ...] = _f((2, 3, 4), 2, 12, length=(1, 11))


@dataclass(frozen=True)
class StylusConfig:
    """Stylus bending: the stylus (``probe.stylus_length_mm``, solid round stem of
    ``probe.stylus_diameter_mm``) is a cantilever of Young's modulus ``youngs_modulus_gpa``
    on the probe head; the probing force bends it (tip deflection P L^3 / (3 E I))."""

    bending: bool = _f(False)
    youngs_modulus_gpa: float = _f(200.0, 1.0, 2000.0)


@dataclass(frozen=True)
class SessionConfig:
    """The session's protocol beyond the artifacts' plans: ``closing_check`` names a sphere
    artifact (type "sphere", not ``plan = "explicit"``) probed again at the end of the session
    with ``closing_points`` random touches over its own pole and cap (a closing check of a
    reference sphere, as ISO 10360-12 / VDI/VDE 2617 practice re-probes one); "" = none. The
    re-probe is a placement of its own after every artifact's, with the sphere's label: the
    calibration fits one centre to both visits (the sphere did not move)."""

    closing_check: str = _f("", doc="a sphere artifact's name; '' = no closing check")
    closing_points: int = _f(20, 1, 10000, doc="touches of the closing re-probe")


#: the sections above: left out of ``Scenario.to_dict()`` while equal to their defaults
OPTIONAL_SECTIONS = ("encoder_spectrum", "backlash", "mount", "thermal", "ball_form", "stylus",
                     "session")


# ------------------------------------------------------- explicit touch plans (armcal plan)
@dataclass(frozen=True)
class TouchConfig:
    """One explicit touch of ``plan = "explicit"``: the point on the artifact and the posture.

    sphere: which sphere of the artifact ("" for a sphere or cone; "a"/"b" for a ball bar;
    "r{i}c{j}" for a ball plate); direction: outward unit direction of the touched point from
    the sphere centre, base frame (cone: unused, [0, 0, 0]); d0_mm: nominal column reading;
    elbow: +1 when, seen from above, the forearm (joint 2 -> probe) turns counter-clockwise
    from link 1 (left), -1 clockwise (right); wrist: the sign of theta3.
    """

    sphere: str = _f("")
    direction: tuple[float, ...] = _f((0.0, 0.0, 0.0), -1.0, 1.0, length=(3, 3))
    d0_mm: float = _f(0.0, -3000.0, 3000.0, required=True)
    elbow: int = _f(1, -1, 1, required=True)
    wrist: int = _f(1, -1, 1, required=True)


def _check_touches(a, where: str) -> None:
    """``plan = "explicit"`` if and only if ``touches`` are given; each names a sphere of its
    artifact, a unit direction (spheres) and branch signs of +-1."""
    if (a.plan == "explicit") != bool(a.touches):
        raise ArmcalError(f"{where}: plan = \"explicit\" needs a non-empty touches list "
                          "(and touches need plan = \"explicit\")")
    spheres = {"sphere": {""}, "cone": {""}, "ball_bar": {"a", "b"}, "socket_pair": {"a", "b"},
               "ball_plate": {f"r{i}c{j}" for i in range(a.rows) for j in range(a.cols)}}
    for k, t in enumerate(a.touches):
        at = f"{where}.touches[{k}]"
        if t.sphere not in spheres[a.type]:
            raise ArmcalError(f"{at}.sphere: expected one of {sorted(spheres[a.type])} for a "
                              f"{a.type}, got {t.sphere!r}")
        if t.elbow not in (-1, 1) or t.wrist not in (-1, 1):
            raise ArmcalError(f"{at}: elbow and wrist: expected -1 or 1")
        norm = math.sqrt(sum(v * v for v in t.direction))
        if a.type != "cone" and abs(norm - 1.0) > 1e-6:
            raise ArmcalError(f"{at}.direction: expected a unit vector, got {list(t.direction)}")


@dataclass(frozen=True)
class ArtifactConfig:
    """One artifact placement.

    type: sphere | ball_bar | ball_plate | cone | socket_pair. Positions are of sphere/seat
    centres [mm]; a socket pair is two cone seats ``name.a``, ``name.b`` ``length_mm`` apart
    along ``direction`` (their centre distance a calibrated length), each held in
    ``n_points`` postures (a ball-in-socket campaign).
    Touch plans (spheres): ``plan = "paper40" | "iso25" | "random"`` (``n_points`` for random)
    over the cap of half-angle ``cap_deg`` around ``pole``. Cone seat: ``n_points``
    articulations at the seat's ball-centre point. ``plan = "explicit"``: the ``touches``
    list (:class:`TouchConfig`) gives every touch and its posture (any artifact type).
    """

    type: str = _f("sphere", choices=("sphere", "ball_bar", "ball_plate", "cone", "socket_pair"))
    name: str = _f("")
    center_mm: tuple[float, ...] = _f((450.0, 0.0, 0.0), -3000.0, 3000.0, length=(3, 3))
    radius_mm: float = _f(12.7, 1.0, 100.0, doc="artifact sphere radius")
    stem_diameter_mm: float = _f(8.0, 0.0, 100.0)
    plan: str = _f("paper40", choices=("paper40", "iso25", "random", "explicit"))
    n_points: int = _f(25, 1, 10000)
    pole: tuple[float, ...] = _f((0.0, 0.0, 1.0), -1.0, 1.0, length=(3, 3))
    cap_deg: float = _f(80.0, 0.0, 180.0)
    length_mm: float = _f(300.0, 10.0, 3000.0, doc="ball bar: calibrated centre distance")
    direction: tuple[float, ...] = _f((0.0, 1.0, 0.0), -1.0, 1.0, length=(3, 3))
    bar_diameter_mm: float = _f(10.0, 0.0, 100.0)
    rows: int = _f(2, 1, 20, doc="ball plate")
    cols: int = _f(2, 1, 20, doc="ball plate")
    pitch_mm: float = _f(100.0, 10.0, 1000.0, doc="ball plate")
    plate_thickness_mm: float = _f(15.0, 1.0, 200.0)
    stem_length_mm: float = _f(20.0, 0.0, 1000.0, doc="ball plate: sphere centre above plate")
    half_angle_deg: float = _f(45.0, 10.0, 80.0, doc="cone seat half-angle")
    touches: tuple[TouchConfig, ...] = _f((), length=(0, 10000), doc="plan = explicit")


def _check_closing(sc) -> None:
    """``session.closing_check``: "" or the name of a sphere artifact with a planned (not
    explicit) touch plan."""
    name = sc.session.closing_check
    if not name:
        return
    ok = [a.name for a in sc.artifacts if a.type == "sphere" and a.plan != "explicit"]
    if name not in ok:
        want = ", ".join(ok) if ok else "none in this scenario"
        raise ArmcalError(f"{sc.source}: session.closing_check: expected \"\" or the name of a "
                          f"sphere artifact without plan = \"explicit\" ({want}), got {name!r}")


@dataclass(frozen=True)
class Scenario:
    name: str = _f("scenario")
    description: str = _f("")
    seed: int = _f(0, 0, 2**63 - 1)
    workers: int = _f(1, 1, 256)
    arm: str = _f("paper_arm", doc="a built-in arm (models/data: paper_arm, aacmm7, aacmm6, "
                  "ur5e, panda) or a URDF / MJCF / armcal TOML file")
    tool_link: str = _f("", optional=True,
                        doc="arm files: the tool link (URDF) or site (MJCF); '' = default")
    errors: ErrorsConfig = field(default_factory=ErrorsConfig)
    compliance: ComplianceConfig = field(default_factory=ComplianceConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    encoder_spectrum: SpectrumConfig = field(default_factory=SpectrumConfig)
    backlash: BacklashConfig = field(default_factory=BacklashConfig)
    mount: MountConfig = field(default_factory=MountConfig)
    thermal: ThermalConfig = field(default_factory=ThermalConfig)
    ball_form: BallFormConfig = field(default_factory=BallFormConfig)
    stylus: StylusConfig = field(default_factory=StylusConfig)
    session: SessionConfig = field(default_factory=SessionConfig)
    artifacts: tuple[ArtifactConfig, ...] = _f((), length=(1, 64))
    source: str = field(default="<memory>", compare=False)

    def __post_init__(self):
        names = [a.name for a in self.artifacts]
        for i, a in enumerate(self.artifacts):
            if not a.name:
                raise ArmcalError(f"{self.source}: artifacts[{i}].name: expected a label")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ArmcalError(f"{self.source}: artifacts: duplicate name(s) {', '.join(dup)}")
        for i, a in enumerate(self.artifacts):
            _check_touches(a, f"{self.source}: artifacts[{i}] ({a.name})")
        if self.errors.mode == "explicit" and len(self.errors.frames) not in (0, 4):
            raise ArmcalError(f"{self.source}: errors.frames: expected 0 or 4 joint frames")
        _check_closing(self)

    def closing_artifact(self) -> ArtifactConfig | None:
        """The sphere artifact re-probed at the end of the session (``session.closing_check``),
        None without a closing check."""
        name = self.session.closing_check
        return next((a for a in self.artifacts if a.name == name), None) if name else None

    def to_dict(self) -> dict:
        """Plain dictionary (lists, no source) accepted by :func:`scenario_from_dict`; the
        :data:`OPTIONAL_SECTIONS` still at their defaults are left out."""
        d = _to_plain(self)
        for name in OPTIONAL_SECTIONS:
            if getattr(self, name) == type(getattr(self, name))():
                del d[name]
        return d

    def content_hash(self) -> str:
        """SHA-256 (hex) of the canonical JSON of :meth:`non_default` — stable across runs and
        across versions: a key added to the schema with a default leaves every existing
        scenario's hash (and so every dataset key) unchanged."""
        text = json.dumps(self.non_default(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def non_default(self) -> dict:
        """:meth:`to_dict` without the fields at their defaults (a section whose fields are all
        at their defaults is left out; a list of tables keeps every entry, each without its
        defaults): what the scenario says beyond the schema's defaults."""
        return _non_default(self)

    def replace(self, overrides: dict, source: str | None = None) -> Scenario:
        """A new scenario with ``overrides`` (nested dict, or dotted keys) merged in, validated
        (errors name ``source``, default: this scenario's)."""
        return scenario_from_dict(merge(self.to_dict(), overrides),
                                  self.source if source is None else source)


# ------------------------------------------------------------------------------ parsing
def _default_of(f):
    return f.default_factory() if f.default_factory is not MISSING else f.default


def _non_default(obj) -> dict:
    """The fields of dataclass ``obj`` that differ from their defaults, as plain values, and
    the required ones (a file states them whatever their value)."""
    out = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if f.name == "source" or (v == _default_of(f) and not f.metadata.get("required")):
            continue
        if is_dataclass(v):
            section = _non_default(v)
            if section:  # (a section of another class can equal the default field by field)
                out[f.name] = section
        elif isinstance(v, tuple) and v and is_dataclass(v[0]):
            out[f.name] = [_non_default(x) for x in v]
        else:
            out[f.name] = _to_plain(v)
    return out


def _to_plain(obj):
    if is_dataclass(obj):
        return {f.name: (_keyed_plain(getattr(obj, f.name)) if f.metadata.get("keyed")
                         else _to_plain(getattr(obj, f.name)))
                for f in fields(obj) if f.name != "source"
                and not (f.metadata.get("optional") and getattr(obj, f.name) == f.default)}
    if isinstance(obj, tuple | list):
        return [_to_plain(v) for v in obj]
    return obj


def _keyed_plain(entries) -> dict:
    """{key: table without its key} of a keyed tuple of tables."""
    return {e.joint: {k: v for k, v in _to_plain(e).items() if k != "joint"} for e in entries}


def _build_keyed(elem, v, meta, key: str, source: str) -> tuple:
    """A keyed tuple of tables from ``{key: table}`` (the key becomes each entry's joint)."""
    if not isinstance(v, dict):
        raise ArmcalError(f"{key}: expected tables [{key.split(': ')[-1]}.<joint>] keyed by "
                          f"joint name or index, got {v!r}")
    n = meta.get("length")
    if n is not None and not n[0] <= len(v) <= n[1]:
        raise ArmcalError(f"{key}: expected {n[0]}..{n[1]} entries, got {len(v)}")
    out = []
    for k, x in v.items():
        if not isinstance(x, dict) or "joint" in x:
            raise ArmcalError(f"{key}.{k}: expected a table (without a 'joint' key)")
        out.append(_build(elem, {**x, "joint": str(k)}, f"{key}.{k}", source))
    return tuple(out)


def merge(base: dict, overrides: dict) -> dict:
    """Deep-merge ``overrides`` into a copy of ``base``; keys may be dotted (``errors.x``)."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        parts = key.split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ArmcalError(f"override {key!r}: {p!r} is not a table")
        last = parts[-1]
        if isinstance(value, dict) and isinstance(node.get(last), dict):
            node[last] = merge(node[last], value)
        else:
            node[last] = copy.deepcopy(value)
    return out


def _describe(lo, hi) -> str:
    if lo is not None and hi is not None:
        return f" in [{lo}, {hi}]"
    if lo is not None:
        return f" >= {lo}"
    return ""


def _scalar(tp, v, meta, where):
    lo, hi, choices = meta.get("lo"), meta.get("hi"), meta.get("choices")
    if tp is bool:
        if not isinstance(v, bool):
            raise ArmcalError(f"{where}: expected true or false, got {v!r}")
        return v
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ArmcalError(f"{where}: expected an integer{_describe(lo, hi)}, got {v!r}")
    elif tp is float:
        v = finite_number(v, where, f"a number{_describe(lo, hi)}")
    elif tp is str:
        if not isinstance(v, str):
            raise ArmcalError(f"{where}: expected a string, got {v!r}")
        if choices and v not in choices:
            raise ArmcalError(f"{where}: expected one of {', '.join(choices)}, got {v!r}")
        return v
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        kind = "an integer" if tp is int else "a number"
        raise ArmcalError(f"{where}: expected {kind}{_describe(lo, hi)}, got {v!r}")
    return v


def _build(cls, d, where: str, source: str):
    if not isinstance(d, dict):
        raise ArmcalError(f"{where}: expected a table, got {d!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in fields(cls) if f.name != "source"}
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ArmcalError(
            f"{where}: unknown key(s) {', '.join(unknown)}; expected one of {', '.join(known)}"
        )
    missing = [n for n, f in known.items() if f.metadata.get("required") and n not in d]
    if missing:
        raise ArmcalError(f"{where}: missing key(s) {', '.join(missing)}")
    kwargs = {}
    for name, v in d.items():
        tp, meta = hints[name], known[name].metadata
        key = f"{where}.{name}" if where != source else f"{source}: {name}"
        if is_dataclass(tp):
            kwargs[name] = _build(tp, v, key, source)
            continue
        if typing.get_origin(tp) is tuple:
            (elem, _) = typing.get_args(tp)
            if meta.get("keyed"):
                kwargs[name] = _build_keyed(elem, v, meta, key, source)
                continue
            if not isinstance(v, list | tuple):
                raise ArmcalError(f"{key}: expected an array, got {v!r}")
            n = meta.get("length")
            if n is not None:
                if not n[0] <= len(v) <= n[1]:
                    want = str(n[0]) if n[0] == n[1] else f"{n[0]}..{n[1]}"
                    raise ArmcalError(f"{key}: expected {want} entries, got {len(v)}")
            if is_dataclass(elem):
                kwargs[name] = tuple(
                    _build(elem, x, f"{key}[{i}]", source) for i, x in enumerate(v)
                )
            else:
                kwargs[name] = tuple(_scalar(elem, x, meta, f"{key}[{i}]") for i, x in enumerate(v))
            continue
        kwargs[name] = _scalar(tp, v, meta, key)
    return cls(**kwargs)


def scenario_from_dict(d: dict, source: str = "<memory>") -> Scenario:
    """Build a validated :class:`Scenario` from a dictionary (TOML layout)."""
    if not isinstance(d, dict):
        raise ArmcalError(f"{source}: expected a table")
    d = dict(d)
    d.pop("source", None)
    # error messages name "file: section.key"
    top = _build_top(d, source)
    return top


def _build_top(d: dict, source: str) -> Scenario:
    hints = typing.get_type_hints(Scenario)
    known = {f.name: f for f in fields(Scenario) if f.name != "source"}
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ArmcalError(
            f"{source}: unknown key(s) {', '.join(unknown)}; expected one of {', '.join(known)}"
        )
    if "artifacts" not in d:
        raise ArmcalError(f"{source}: artifacts: expected at least one [[artifacts]] table")
    kwargs = {}
    for name, v in d.items():
        tp, meta = hints[name], known[name].metadata
        where = f"{source}: {name}"
        if is_dataclass(tp):
            kwargs[name] = _build(tp, v, where, source)
        elif name == "artifacts":
            if not isinstance(v, list) or not (1 <= len(v) <= 64):
                raise ArmcalError(f"{where}: expected 1..64 [[artifacts]] tables")
            kwargs[name] = tuple(
                _build(ArtifactConfig, x, f"{where}[{i}]", source) for i, x in enumerate(v)
            )
        else:
            kwargs[name] = _scalar(tp, v, meta, where)
    return Scenario(**kwargs, source=source)


def read_toml(path: str | Path, builtin_dir: Path, kind: str) -> tuple[dict, Path]:
    """Parse a TOML file; a bare name (no suffix, not a file) looks in ``builtin_dir``.

    Returns (content, resolved path); unreadable, oversized, non-UTF-8 or invalid files raise
    ArmcalError (``kind``: "scenario", "suite", names the file in messages).
    """
    p = Path(path)
    if not p.is_file() and not p.suffix and (builtin_dir / f"{p}.toml").exists():
        p = builtin_dir / f"{p}.toml"
    elif not p.exists() and not p.suffix and len(p.parts) == 1:  # a built-in name, mistyped
        names = sorted(q.stem for q in builtin_dir.glob("*.toml"))
        raise ArmcalError(f"{path}: no such file and no built-in {kind} of that name; the "
                          f"built-in {kind}s are {', '.join(names)}")
    text = read_text(p, "TOML")
    try:
        return tomllib.loads(text), p
    except tomllib.TOMLDecodeError as e:
        raise ArmcalError(f"{path}: not valid TOML ({e})") from None
    except RecursionError:
        raise ArmcalError(f"{path}: not valid TOML for a {kind} file (nested too deeply)") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (a bare name looks in ``scenarios/``)."""
    d, _ = read_toml(path, SCENARIO_DIR, "scenario")
    return scenario_from_dict(d, str(path))


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped in ``scenarios/`` (every ``*.toml`` there, sorted)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def dumps_scenario(d: dict, header: str = "") -> str:
    """TOML text of a scenario dictionary (what :func:`scenario_from_dict` accepts), written
    by ``tomli_w`` (floats round-trip exactly); ``header`` lines become leading comments."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    return "\n".join(lines) + ("\n" if lines else "") + tomli_w.dumps(d)
