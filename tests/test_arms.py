"""Any serial arm: the readers, every model on random 6- and 7-joint chains against an
independent URDF FK (yourdfpy), Jacobians against finite differences, batched = loop, the
rank rule against an independent SVD, and every bad arm file refused in one line."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.calib.kinematics.arm import ArmDescription, JointSpec
from armcal.calib.kinematics.general import GENERAL_MODELS
from armcal.cli.main import main
from armcal.models.arms import load_arm

yourdfpy = pytest.importorskip("yourdfpy")

MIN_DH_ANGLE = math.radians(5.0)


def _axis(rng) -> np.ndarray:
    if rng.random() < 0.4:  # an axis along +-x, +-y or +-z (as most URDFs have)
        return np.eye(3)[rng.integers(3)] * rng.choice([-1.0, 1.0])
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_urdf(rng, n: int, prismatic: int = -1, fixed: bool = True) -> str:
    """A URDF of a random serial chain of n joints (one prismatic at index ``prismatic``),
    fixed joints before the first and after the last, a finger with a mimic off the chain."""
    def origin():
        xyz = " ".join(f"{v:.17g}" for v in rng.uniform(-0.3, 0.3, 3))
        rpy = " ".join(f"{v:.17g}" for v in rng.uniform(-3, 3, 3))
        return f'<origin xyz="{xyz}" rpy="{rpy}"/>'

    links = ["base"] + [f"l{j}" for j in range(n)]
    parts = ['<robot name="rand">', '<link name="world"/>']
    parts += [f'<link name="{lk}"/>' for lk in links] + ['<link name="tool"/>',
                                                          '<link name="finger"/>']
    parts.append(f'<joint name="mount" type="fixed"><parent link="world"/><child '
                 f'link="base"/>{origin() if fixed else ""}</joint>')
    for j in range(n):
        kind = "prismatic" if j == prismatic else "revolute"
        ax = " ".join(f"{v:.17g}" for v in _axis(rng))
        parts.append(f'<joint name="j{j}" type="{kind}"><parent link="{links[j]}"/>'
                     f'<child link="{links[j + 1]}"/>{origin()}<axis xyz="{ax}"/>'
                     f'<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>')
    parts.append(f'<joint name="tool_joint" type="fixed"><parent link="{links[-1]}"/>'
                 f'<child link="tool"/>{origin()}</joint>')
    parts.append(f'<joint name="finger_joint" type="prismatic"><parent link="{links[-1]}"/>'
                 '<child link="finger"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" '
                 'effort="1" velocity="1"/><mimic joint="j0"/></joint>')
    return "\n".join(parts + ["</robot>"])


def _dh_ok(arm: ArmDescription) -> bool:
    """Consecutive nominal axes at least 5 deg from parallel (DH's condition)."""
    R, _, _ = arm.joint_frames(np.zeros((1, arm.n_joints)))
    w = np.array([R[j, 0] @ js.axis for j, js in enumerate(arm.joints)])
    cos = np.abs(np.sum(w[1:] * w[:-1], axis=1))
    return bool(np.all(cos <= math.cos(MIN_DH_ANGLE)))


def _chain(tmp_path, seed: int, n: int, prismatic: int = -1):
    """(arm, yourdfpy robot) of a random chain; DH's 5-degree condition met."""
    rng = np.random.default_rng(seed)
    for _ in range(50):
        text = random_urdf(rng, n, prismatic)
        path = tmp_path / f"rand{seed}.urdf"
        path.write_text(text)
        arm = load_arm(path, "tool")
        if _dh_ok(arm):
            robot = yourdfpy.URDF.load(str(path), load_meshes=False,
                                       build_collision_scene_graph=False)
            return arm, robot
    raise AssertionError("no chain met the DH condition")


def _urdf_tips(robot, arm, q):
    out = []
    for row in q:
        robot.update_cfg(dict(zip(arm.joint_names, (float(v) for v in row), strict=True)))
        out.append(robot.get_transform("tool", "world")[:3, 3])
    return np.array(out)


CHAINS = [(11, 6, -1), (12, 7, -1), (13, 7, 2), (14, 6, 0)]


@pytest.mark.parametrize("seed,n,prismatic", CHAINS)
def test_every_model_equals_an_independent_urdf_fk(tmp_path, seed, n, prismatic):
    arm, robot = _chain(tmp_path, seed, n, prismatic)
    q = np.random.default_rng(seed).uniform(-2, 2, (25, n))
    ref = _urdf_tips(robot, arm, q)
    assert np.abs(arm.tips(q) - ref).max() < 1e-12
    for name in GENERAL_MODELS:
        m = get_model(name, arm)
        x = m.nominal_params
        assert np.abs(m.tips(x, q) - ref).max() < 1e-12, name  # compiled
        assert np.abs(m.tips_reference(x, q) - ref).max() < 1e-12, name  # numpy


def test_mdh_adds_beta_only_where_consecutive_axes_are_parallel(tmp_path):
    text = random_urdf(np.random.default_rng(3), 6)
    arm = load_arm(_write(tmp_path, "p.urdf", text), "tool")
    # make joints 2 and 3 parallel at q = 0: same axis, origin without rotation
    js = list(arm.joints)
    js[3] = JointSpec("j3", "revolute", [0.2, 0.1, 0.05], [0, 0, 0], js[2].axis, -2, 2)
    par = ArmDescription("par", tuple(js), arm.tool_xyz, arm.tool_rpy)
    m = get_model("mdh", par)
    assert [p.name for p in m.parameters if p.name.endswith(".beta")] == ["j2.beta"]
    q = np.random.default_rng(0).uniform(-2, 2, (20, 6))
    assert np.abs(m.tips(m.nominal_params, q) - par.tips(q)).max() < 1e-12
    assert np.abs(get_model("dh", par).tips(get_model("dh", par).nominal_params, q)
                  - par.tips(q)).max() < 1e-12


def _write(tmp_path, name: str, text: str):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", GENERAL_MODELS)
def test_jacobians_match_finite_differences_and_batch_equals_loop(tmp_path, name):
    arm, _ = _chain(tmp_path, 12, 7)
    m = get_model(name, arm)
    rng = np.random.default_rng(1)
    x = m.nominal_params + 1e-3 * rng.normal(size=m.n_params)
    q = rng.uniform(-2, 2, (9, 7))
    P, Jp = m.jacobian_params(x, q)
    h = 1e-6
    for k in range(m.n_params):
        e = np.zeros(m.n_params)
        e[k] = h
        fd = (m.tips(x + e, q) - m.tips(x - e, q)) / (2 * h)
        assert np.abs(fd - Jp[..., k]).max() < 1e-7, m.parameters[k].name
    _, Jq = m.jacobian_joints(x, q)
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        fd = (m.tips(x, q + e) - m.tips(x, q - e)) / (2 * h)
        assert np.abs(fd - Jq[..., j]).max() < 1e-7
    X = x + 1e-4 * rng.normal(size=(5, m.n_params))
    batch = m.tips(X, q)
    for b in range(5):
        assert np.array_equal(batch[b], m.tips(X[b], q))


def test_rank_on_a_random_chain_equals_an_independent_svd(tmp_path):
    from armcal.calib.io.data import ProbeData
    from armcal.calib.problem.artifacts import ArtifactSet
    from armcal.calib.problem.linearise import rank_at
    from armcal.calib.problem.residuals import Problem

    arm, _ = _chain(tmp_path, 11, 6)
    m = get_model("rpy", arm)
    rng = np.random.default_rng(5)
    q = rng.uniform(-2, 2, (120, 6))
    labels = np.array([f"P{k % 4}" for k in range(120)], dtype=object)
    arts = ArtifactSet({}, (("P0", "P1", 0.05),), ("P0", "P1", "P2", "P3"))
    p = Problem(m, ProbeData(labels, q), arts, m.nominal_params)
    u = p.initial()
    # independent: the Jacobian by central differences of the residuals, its own SVD
    s = p.column_scales
    h = 1e-3  # column units (1 urad, 1 um): rounding noise far below the rank threshold
    J = np.column_stack([(p.residuals(u + h * s[k] * np.eye(len(u))[k])
                          - p.residuals(u - h * s[k] * np.eye(len(u))[k])) / (2 * h)
                         for k in range(len(u))])
    sv = np.linalg.svd(J, compute_uv=False)
    assert rank_at(p, u) == int(np.sum(sv > 1e-7 * sv[0]))
    assert rank_at(p, u) < p.n_unknowns  # the base frame, for one, is not observable


# ----------------------------------------------------------------------- readers, refusals
REPO = Path(__file__).resolve().parents[1]
PANDA = str(REPO / "scenarios/data/mukca/urdf/panda.urdf")


def test_panda_reads_with_its_finger_mimic_off_the_chain():
    arm = load_arm(PANDA, "ball_link")
    assert arm.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert arm.notes and "no <inertial>" in arm.notes[0]
    robot = yourdfpy.URDF.load(PANDA, load_meshes=False, build_collision_scene_graph=False)
    q = np.random.default_rng(0).uniform(arm.ranges[:, 0], arm.ranges[:, 1], (10, 7))
    ref = []
    for row in q:
        robot.update_cfg(dict(zip(arm.joint_names, row, strict=True)))
        ref.append(robot.get_transform("ball_link", robot.base_link)[:3, 3])
    assert np.abs(arm.tips(q) - np.array(ref)).max() < 1e-12


_J = ('<joint name="a" type="{t}"><parent link="b"/><child link="c"/>{axis}{extra}'
      '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
_ROBOT = '<robot name="r"><link name="b"/><link name="c"/>{}</robot>'
BAD_ARMS = {
    "no_path.urdf": ('<robot name="r"><link name="b"/><link name="c"/><link name="d"/>'
                     + _J.format(t="revolute", axis='<axis xyz="0 0 1"/>', extra="")
                     + "</robot>", "no path", "d"),
    "no_axis.urdf": (_ROBOT.format(_J.format(t="revolute", axis="", extra="")), "axis", "c"),
    "mimic.urdf": (_ROBOT.format(_J.format(t="revolute", axis='<axis xyz="0 0 1"/>',
                                           extra='<mimic joint="x"/>')), "mimic", "c"),
    "type.urdf": (_ROBOT.format(_J.format(t="spherical", axis='<axis xyz="0 0 1"/>',
                                          extra="")), "unknown joint type", "c"),
    "notxml.urdf": ("robot: not xml <<", "not XML", "c"),
    "bomb.urdf": ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
                  '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;">]><robot name="&b;"/>', "entit", "c"),
    "leaves.urdf": ('<robot name="r"><link name="b"/><link name="c"/><link name="d"/>'
                    + _J.format(t="revolute", axis='<axis xyz="0 0 1"/>', extra="")
                    + _J.format(t="revolute", axis='<axis xyz="0 0 1"/>', extra="")
                    .replace('name="a"', 'name="e"').replace('link="c"', 'link="d"')
                    + "</robot>", "several leaf links", None),
    "bad.toml": ('[arm]\n[[arm.joints]]\nname = "j"\ntype = "ball"\n', "unknown joint type",
                 None),
}


@pytest.mark.parametrize("name", sorted(BAD_ARMS))
def test_bad_arm_files_are_refused_in_one_line(tmp_path, capsys, name):
    text, expected, tool = BAD_ARMS[name]
    path = _write(tmp_path, name, text)
    joints = _write(tmp_path, "j.csv", "a_rad\n0.1\n")
    argv = ["predict", "--arm", str(path), str(joints), "--out", str(tmp_path / "t.csv")]
    if tool:
        argv[3:3] = ["--tool-link", tool]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err, err
    assert not (tmp_path / "t.csv").exists()


def test_mjcf_arm_matches_mujoco(tmp_path):
    import mujoco

    xml = """<mujoco model="two"><worldbody>
      <body name="b1" pos="0 0 0.3" quat="0.9 0.1 0.2 0.3">
        <joint name="j1" type="hinge" axis="0 1 1" pos="0.01 0 0" range="-100 100" ref="17"/>
        <geom type="sphere" size="0.05" mass="1"/>
        <body name="b2" pos="0.2 0 0" euler="10 20 30">
          <joint name="j2" type="slide" axis="1 0 0" range="0 0.1"/>
          <joint name="j3" type="hinge" axis="0 0 1" pos="0 0.02 0"/>
          <geom type="sphere" size="0.02" mass="0.5" pos="0.1 0 0"/>
          <site name="tip" pos="0.1 0.05 0.02"/>
        </body></body></worldbody></mujoco>"""
    path = _write(tmp_path, "a.xml", xml)
    arm = load_arm(path, "tip")
    assert arm.joint_kinds == ("revolute", "prismatic", "revolute")
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    q = np.random.default_rng(0).uniform(0, 0.1, (10, 3))
    ref = []
    for row in q:
        d.qpos[:] = row
        mujoco.mj_kinematics(m, d)
        ref.append(d.site_xpos[0].copy())
    assert np.abs(arm.tips(q) - np.array(ref)).max() < 1e-12
    assert arm.joints[0].mass == pytest.approx(1.0) and arm.joints[2].mass == pytest.approx(0.5)
    with pytest.raises(ArmcalError, match="no site named 'x'"):
        load_arm(path, "x")


def test_toml_dh_table_and_the_paper_arm(tmp_path):
    from armcal.models import nominal_parameters

    paper = load_arm(REPO / "models/data/paper_arm.toml")
    q = np.random.default_rng(0).uniform(paper.ranges[:, 0], paper.ranges[:, 1], (20, 4))
    assert np.abs(paper.tips(q) - get_model("rpy").tips(nominal_parameters("rpy"), q)).max() \
        < 1e-12
    rows = [(0.1, 0.089, 0.0, 1.3), (0.2, 0.01, -0.425, 0.3)]
    text = '[arm]\nconvention = "dh"\n' + "".join(
        f'[[arm.joints]]\nname = "j{i}"\ntype = "{t}"\ntheta_rad = {th}\nd_mm = {d * 1e3}\n'
        f'a_mm = {a * 1e3}\nalpha_rad = {al}\n{"range_mm = [0, 100]" if t == "prismatic" else "range_deg = [-90, 90]"}\n'  # noqa: E501
        for i, ((th, d, a, al), t) in enumerate(zip(rows, ("revolute", "prismatic"),
                                                    strict=True))) + \
        '[arm.tool]\nxyz_mm = [1, 2, 3]\n'
    arm = load_arm(_write(tmp_path, "dh.toml", text))
    q = np.column_stack([np.linspace(-1, 1, 7), np.linspace(0, 0.1, 7)])

    def dh(th, d, a, al):
        c, s, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        return np.array([[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s],
                         [0, sa, ca, d], [0, 0, 0, 1]])

    for row, got in zip(q, arm.tips(q), strict=True):
        (t0, d0, a0, l0), (t1, d1, a1, l1) = rows
        T = dh(t0 + row[0], d0, a0, l0) @ dh(t1, d1 + row[1], a1, l1)
        assert np.abs((T @ [1e-3, 2e-3, 3e-3, 1])[:3] - got).max() < 1e-15


def test_probe_csv_of_an_arm_names_the_expected_columns(tmp_path):
    from armcal.calib.io.probes import read_probe_csv

    arm = load_arm(PANDA, "ball_link")
    path = _write(tmp_path, "p.csv", "artifact,d0_mm,theta1_rad\nA,1,2\n")
    with pytest.raises(ArmcalError, match="panda_joint1_rad,panda_joint2_rad"):
        read_probe_csv(path, arm)
