"""export-model: MJCF and URDF of every geometric model reproduce `armcal predict` to 1e-9 mm
on the files as written and read back; carried terms survive; bad input is one line, exit 2."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from armcal.calib import MODELS, get_model
from armcal.calib.io.calibration import Calibration, write_calibration
from armcal.calib.io.joints import write_joints_csv
from armcal.cli import main
from armcal.models import joint_ranges, nominal_parameters
from armcal.sim.synthetic import perturb

yourdfpy = pytest.importorskip("yourdfpy")

TOL_MM = 1e-9
JOINTS = ("d0", "theta1", "theta2", "theta3")


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def joints():
    r = joint_ranges()
    return np.random.default_rng(11).uniform(r[:, 0], r[:, 1], (60, 4))


def calibrated(name: str, seed: int = 3, extra: dict | None = None) -> Calibration:
    """A plausible calibrated parameter set: nominal + 0.05 deg / 0.05 mm / 150 ppm errors."""
    x = perturb(name, nominal_parameters(name), np.random.default_rng(seed),
                ratio_sigma=150e-6)
    return Calibration(get_model(name), x, fit={"method": "lm", "rms_um": 1.0},
                       extra=extra or {})


def gain_of(model, params) -> np.ndarray:
    g = np.ones(4)
    if "scale_0" in model.names:
        g[0] += params[model.index("scale_0")]
    return g


def mujoco_tips(path, q) -> np.ndarray:
    """Independent reader: MuJoCo loads the file, the documented joint map is applied."""
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    gain = m.numeric("armcal_joint_gain").data
    adr = [m.joint(n).qposadr[0] for n in JOINTS]
    out = []
    for row in q:
        d.qpos[adr] = gain * row
        mujoco.mj_kinematics(m, d)
        out.append(d.site("probe").xpos.copy())
    return np.array(out)


def urdf_tips(path, q, gain) -> np.ndarray:
    robot = yourdfpy.URDF.load(str(path), load_meshes=False)
    out = []
    for row in q:
        robot.update_cfg(dict(zip(JOINTS, gain * row, strict=True)))
        out.append(robot.get_transform("probe", robot.base_link)[:3, 3])
    return np.array(out)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_round_trip_every_model(name, tmp_path, joints, capsys):
    cal = calibrated(name)
    cal_path, xml, urdf = tmp_path / "cal.json", tmp_path / "arm.xml", tmp_path / "arm.urdf"
    write_calibration(cal_path, cal)
    code, _, err = run(["export-model", cal_path, "--mjcf", xml, "--urdf", urdf], capsys)
    assert code == 0, err
    ref = cal.model.tips(cal.params, joints)
    gain = gain_of(cal.model, cal.params)
    assert np.abs(mujoco_tips(xml, joints) - ref).max() * 1e3 <= TOL_MM
    assert np.abs(urdf_tips(urdf, joints, gain) - ref).max() * 1e3 <= TOL_MM
    assert yourdfpy.URDF.load(str(urdf), load_meshes=False).validate()
    if gain[0] != 1.0:
        assert "scale_0" in err and "warning" in err
    # armcal predict on the exported files equals predict on the calibration
    jpath = tmp_path / "joints.csv"
    write_joints_csv(jpath, joints)
    tips = {}
    for src in (cal_path, xml, urdf):
        out = tmp_path / f"tips_{src.suffix[1:]}.csv"
        code, _, err = run(["predict", "--calibration", src, jpath, "--out", out], capsys)
        assert code == 0, err
        tips[src.suffix] = np.loadtxt(out, delimiter=",", skiprows=1)
    for k in (".xml", ".urdf"):
        assert np.abs(tips[k] - tips[".json"]).max() <= TOL_MM


def test_numbers_survive_the_text(tmp_path):
    """Every body offset in the file is bit-identical to the collapsed chain (a 6-digit writer
    would lose a 1.23 um offset)."""
    from armcal.models.export.chain import arm_export, segments

    cal = calibrated("rpy")
    cal.params[cal.model.index("dy_2")] += 1.23e-6
    write_calibration(tmp_path / "cal.json", cal)
    assert main(["export-model", str(tmp_path / "cal.json"), "--mjcf",
                 str(tmp_path / "a.xml")]) == 0
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "a.xml"))
    frames, _, _ = segments(cal.model, cal.params)
    for j, body in enumerate(("carriage", "link1", "link2", "link3")):
        assert np.array_equal(m.body(body).pos, frames[j][:3, 3])
    assert np.array_equal(m.site("probe").pos, frames[4][:3, 3])
    assert arm_export(cal, str(tmp_path / "cal.json")).name == "armcal_calibrated_rpy"


def test_terms_and_loads_are_carried_and_applied(tmp_path, capsys, joints):
    """A model with error terms: the file's kinematics is its geometry, the terms and loads
    are carried verbatim, and `armcal predict` on the exported file applies them (the probe
    force of the joints file included) exactly as on the calibration JSON."""
    from armcal.models.export.reader import read_exported
    from armcal.models.loads import nominal_for_spec, nominal_loads

    model, x0 = nominal_for_spec("rpy+:compliance,encoder2", nominal_loads(probe_force_n=0.2))
    rng = np.random.default_rng(5)
    x = perturb("rpy+", x0[: model.n_base], rng, ratio_sigma=150e-6)
    terms = x0[model.n_base:] + 1e-6 * rng.normal(size=model.n_params - model.n_base)
    cal = Calibration(model, np.concatenate([x, terms]), fit={"method": "lm", "rms_um": 1.0},
                      loads=model.loads)
    write_calibration(tmp_path / "cal.json", cal)
    on_file = json.loads((tmp_path / "cal.json").read_text())
    xml, urdf = tmp_path / "a.xml", tmp_path / "a.urdf"
    code, _, err = run(["export-model", tmp_path / "cal.json", "--mjcf", xml, "--urdf", urdf],
                       capsys)
    assert code == 0, err
    assert "terms (compliance, encoder)" in err and "loads" in err and "scale_0" in err
    q = joints[:8]
    for path in (xml, urdf):
        arm = read_exported(str(path))
        assert arm.carried_terms() == {"terms": on_file["terms"], "loads": on_file["loads"]}
        assert np.max(np.abs(arm.tips(q) - model.base.tips(x, q))) * 1e3 <= TOL_MM
    sidecar = json.loads((tmp_path / "a.urdf.armcal.json").read_text())
    assert sidecar == read_exported(str(urdf)).carried
    jpath = tmp_path / "j.csv"
    forces = 0.2 * rng.normal(size=(len(q), 3))
    write_joints_csv(jpath, q, forces=forces)
    tips = {}
    for name, src in (("json", tmp_path / "cal.json"), ("mjcf", xml), ("urdf", urdf)):
        code, _, err = run(["predict", "--calibration", src, jpath, "--out",
                            tmp_path / f"{name}.csv"], capsys)
        assert code == 0, err
        tips[name] = np.loadtxt(tmp_path / f"{name}.csv", delimiter=",", skiprows=1)
    assert np.max(np.abs(tips["mjcf"] - tips["json"])) <= TOL_MM
    assert np.max(np.abs(tips["urdf"] - tips["json"])) <= TOL_MM
    rigid = model.base.tips(x, q) * 1e3
    assert np.max(np.abs(tips["json"] - rigid)) > 1e-4  # the terms moved the probe


@pytest.fixture(scope="module")
def exported_with_terms(tmp_path_factory):
    """(MJCF, URDF) of a calibration with error terms (compliance, encoder harmonics)."""
    from armcal.models.loads import nominal_for_spec, nominal_loads

    d = tmp_path_factory.mktemp("terms")
    model, x0 = nominal_for_spec("rpy+:compliance,encoder2", nominal_loads(probe_force_n=0.2))
    x = x0 + 1e-6 * np.random.default_rng(6).normal(size=model.n_params)
    write_calibration(d / "cal.json", Calibration(model, x, fit={"method": "lm"},
                                                  loads=model.loads))
    assert main(["export-model", str(d / "cal.json"), "--mjcf", str(d / "a.xml"), "--urdf",
                 str(d / "a.urdf")]) == 0
    return d / "a.xml", d / "a.urdf"


def _first_term(text: str) -> str:
    """The first encoder harmonic of the carried calibration, as written in the file."""
    i = text.index('"a1_arcsec": ', text.index('"calibration"'))
    return text[i:text.index(",", i)]


@pytest.mark.parametrize("kind", [0, 1], ids=["mjcf", "urdf"])
@pytest.mark.parametrize("damage,needle", [
    ("term", "do not match their sha256: the file was edited"),
    ("every-copy-of-the-term", "do not match their sha256: the file was edited"),
    ("duplicate-key", "duplicate key 'format'"),
    ("no-sha256", "have no sha256"),
])
def test_an_edited_carried_term_is_refused_like_edited_geometry(
        exported_with_terms, tmp_path, capsys, kind, damage, needle):
    """The issue's case: +500 urad/(N m) on a carried term was applied silently while an
    edited geometry was refused; a duplicate key was accepted (plain json.loads)."""
    src = exported_with_terms[kind]
    text = src.read_text()
    if damage == "term":
        old = _first_term(text)
        text = text.replace(old, '"a1_arcsec": 500.0', 1)
    elif damage == "every-copy-of-the-term":
        text = text.replace(_first_term(text), '"a1_arcsec": 500.0')
    elif damage == "duplicate-key":
        text = text.replace('"format": ', '"format": "x", "format": ', 1)
    else:
        i = text.index('"sha256": "', text.index('"scale_0_ppm"'))
        text = text[:i] + '"x": 1' + text[text.index('"', i + 12) + 1:]
    p = tmp_path / src.name
    p.write_text(text)
    jpath = tmp_path / "j.csv"
    write_joints_csv(jpath, np.zeros((2, 4)) + 0.3)
    code, _, err = run(["predict", "--calibration", p, jpath, "--out", tmp_path / "t.csv"],
                       capsys)
    assert code == 2 and needle in err and str(p) in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "t.csv").exists()


def test_truth_file_gives_the_true_arm(tmp_path, capsys):
    """TRUTH.json of an arm with column tilt and scale: the export is the simulator's rigid
    true arm (its own MuJoCo model, built by models.builder) to 1e-9 mm."""
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import TrueArm, build_world, truth_dict

    world = build_world(load_scenario("complete"), seed=4)
    assert world.geometry.tilt_x != 0 and world.geometry.scale != 0
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps(truth_dict(world)))
    code, _, err = run(["export-model", truth, "--mjcf", tmp_path / "t.xml", "--urdf",
                        tmp_path / "t.urdf"], capsys)
    assert code == 0, err
    assert "physical" in err and "scale_0" in err
    q = TrueArm(world).random_joints(40, np.random.default_rng(5))
    ref = TrueArm(world).rigid_tip(q)
    gain = np.array([1 + world.geometry.scale, 1, 1, 1])
    assert np.abs(mujoco_tips(tmp_path / "t.xml", q) - ref).max() * 1e3 <= TOL_MM
    assert np.abs(urdf_tips(tmp_path / "t.urdf", q, gain) - ref).max() * 1e3 <= TOL_MM
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "t.xml"))
    assert m.site("probe").size[0] == pytest.approx(world.probe.ball_radius)


@pytest.mark.parametrize("content,expect", [
    ("not json", "not valid JSON"),
    ('{"schema_version": 1, "model": "rpy", "parameters": []}', "'parameters'"),
    ('{"schema_version": 1, "model": "abc", "parameters": []}', "unknown model"),
    ('{"schema_version": 1, "model": "rpy", "parameters": [{}, {}, {}, {}], '
     '"rpy_exact": false, "rpy_plus": 3}', "parameters[0]"),
])
def test_bad_calibration_is_one_line_exit_2(tmp_path, capsys, content, expect):
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    code, out, err = run(["export-model", bad, "--mjcf", tmp_path / "a.xml", "--urdf",
                          tmp_path / "a.urdf"], capsys)
    assert code == 2 and expect in err and err.count("\n") == 1 and str(bad) in err
    assert not list(tmp_path.glob("a.*"))


def test_bad_exported_files_are_one_line_exit_2(tmp_path, capsys):
    jpath = tmp_path / "j.csv"
    write_joints_csv(jpath, np.zeros((1, 4)))
    (tmp_path / "x.xml").write_text("<mujoco><worldbody><body>")
    (tmp_path / "y.xml").write_text("<mujoco><worldbody/></mujoco>")
    (tmp_path / "z.urdf").write_text("<robot name='r'><link name='a'/></robot>")
    for f, expect in (("x.xml", "not XML"), ("y.xml", "joint named 'd0'"),
                      ("z.urdf", "joint named 'd0'"),
                      ("missing.urdf", "No such file")):
        code, _, err = run(["predict", "--calibration", tmp_path / f, jpath, "--out",
                            tmp_path / "t.csv"], capsys)
        assert code == 2 and expect in err and err.count("\n") == 1, err
    assert not (tmp_path / "t.csv").exists()
    write_calibration(tmp_path / "c.json", calibrated("rpy"))
    assert main(["export-model", str(tmp_path / "c.json"), "--mjcf", str(tmp_path / "a.xml")]) == 0
    code, _, err = run(["predict", "--calibration", tmp_path / "a.xml", jpath, "--out",
                        tmp_path / "t.csv", "--uncertainty"], capsys)
    assert code == 2 and "covariance" in err


# ------------------------------------------------------------------ what the files show
RENDER = """
import sys, mujoco
m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 240, 320)
cam = mujoco.MjvCamera(); mujoco.mjv_defaultFreeCamera(m, cam)
r.update_scene(d, cam)
print(r.render().mean())
"""


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("exported")
    write_calibration(d / "cal.json", calibrated("rpy"))
    assert main(["export-model", str(d / "cal.json"), "--mjcf", str(d / "a.xml"), "--urdf",
                 str(d / "a.urdf")]) == 0
    return d


def test_exported_mjcf_renders_lit_on_a_floor(exported):
    """Offscreen (MUJOCO_GL=egl, in a child process): the picture is not black (mean pixel
    value over 80 of 255; without the light and floor it was about 3)."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    run = subprocess.run([sys.executable, "-c", RENDER, str(exported / "a.xml")], env=env,
                         capture_output=True, text=True, timeout=120, check=False)
    if run.returncode != 0:
        pytest.skip(f"no offscreen GL here: {run.stderr.strip().splitlines()[-1:]}")
    assert float(run.stdout.strip()) > 80
    m = mujoco.MjModel.from_xml_path(str(exported / "a.xml"))
    assert m.nlight >= 1 and mujoco.mjtGeom.mjGEOM_PLANE in set(m.geom_type)


def test_probe_ball_is_outside_the_link3_tube(exported):
    """The whole probe ball lies beyond the end of link 3's tube (the stylus spans the gap):
    every point of the ball is farther along the tube's axis than the tube's end face."""
    m = mujoco.MjModel.from_xml_path(str(exported / "a.xml"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    body = m.body("link3").id
    geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body]
    tube = [g for g in geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER]
    ball = [g for g in geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
    assert len(tube) == 1 and len(ball) == 1
    t, b = tube[0], ball[0]
    axis = d.geom_xmat[t].reshape(3, 3)[:, 2]  # a cylinder's axis: its local z
    half = m.geom_size[t][1]
    along = float(np.dot(d.geom_xpos[b] - d.geom_xpos[t], axis))
    assert abs(along) - m.geom_size[b][0] > half + 1e-3  # clear of the end face by > 1 mm
    assert np.allclose(d.geom_xpos[b], d.site("probe").xpos, atol=1e-12)


def test_urdf_has_collision_geometry_and_joint_limits(exported):
    import xml.etree.ElementTree as ET

    from armcal.models.export.urdf import joint_limits

    robot = ET.parse(exported / "a.urdf").getroot()
    for link in robot.iter("link"):
        vis = [v.find("geometry")[0] for v in link.findall("visual")]
        col = [c.find("geometry")[0] for c in link.findall("collision")]
        assert [(g.tag, g.attrib) for g in vis] == [(g.tag, g.attrib) for g in col]
    assert sum(len(link.findall("collision")) for link in robot.iter("link")) >= 5
    for j in robot.iter("joint"):
        lim = j.find("limit")
        if j.get("type") == "fixed":
            continue
        effort, velocity = joint_limits(j.get("type"))
        assert float(lim.get("effort")) == effort > 0
        assert float(lim.get("velocity")) == velocity > 0
