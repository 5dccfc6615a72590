"""The closing check (scenario section ``[session]``): a reference sphere re-probed at the end
of the session, as its own placement under the sphere's label (docs/simulation.md)."""

import json

import numpy as np
import pytest

from armcal.calib.errors import ArmcalError
from armcal.calib.problem.geometry import fit_sphere
from armcal.cli.main import main
from armcal.scenarios.schema import dumps_scenario, load_scenario
from armcal.sim import simulate_scenario
from armcal.sim.arms import build_world
from armcal.sim.chain.truearm import ChainTrueArm
from armcal.sim.probing import touch_tasks

#: main's content hashes before the section existed (commit b2e54a3): a scenario without
#: ``[session]`` keeps its hash, so its dataset keys
MAIN_HASHES = {
    "aacmm7": "ee015ad1d46afff624f9ad31cc1ce092eba34b5588fc68b66da472dfc6d56507",
    "complete": "b3b8788f22a9d262998bc6c8e525b724a69b0bec5864d0702984d1f2d63e00e9",
}
CLOSING = {"session": {"closing_check": "S1", "closing_points": 20}}
S1 = {"name": "S1", "center_mm": [700.0, 0.0, 150.0], "radius_mm": 12.7, "plan": "random",
      "n_points": 20, "pole": [0.0, 0.0, 1.0], "cap_deg": 100.0}
ALPHA = 23.1e-6  # [1/K] every link (aluminium)
DRIFT = {"enabled": True, "expansion_ppm_per_k": [ALPHA * 1e6], "drift_k_per_h": 3.0}


def _same_tasks(a, b) -> bool:
    return len(a) == len(b) and all(
        (x.index, x.placement, x.touch, x.label, x.kind, x.time, x.temperature, x.max_shank)
        == (y.index, y.placement, y.touch, y.label, y.kind, y.time, y.temperature, y.max_shank)
        and np.array_equal(x.target, y.target) and np.array_equal(x.normal, y.normal)
        for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("name", ["aacmm7", "complete"])
def test_without_a_session_section_nothing_changes(name):
    sc = load_scenario(name)
    default = sc.replace({"session": {"closing_check": "", "closing_points": 20}})
    assert sc.content_hash() == default.content_hash() == MAIN_HASHES[name]
    assert "session" not in sc.to_dict() and default.to_dict() == sc.to_dict()
    assert _same_tasks(touch_tasks(build_world(sc)), touch_tasks(build_world(default)))


@pytest.mark.parametrize("name", ["aacmm7", "complete"])
def test_the_closing_check_appends_a_placement_and_leaves_the_first_touches(name):
    sc = load_scenario(name)
    on = sc.replace(CLOSING)
    assert on.content_hash() != sc.content_hash() and on.to_dict()["session"] == CLOSING["session"]
    before, after = touch_tasks(build_world(sc)), touch_tasks(build_world(on))
    assert _same_tasks(before, after[:len(before)])
    extra = after[len(before):]
    assert len(extra) == 20 and {t.label for t in extra} == {"S1"}
    assert [t.touch for t in extra] == list(range(20))
    assert {t.placement for t in extra} == {before[-1].placement + 1}
    assert [t.index for t in extra] == list(range(len(before), len(before) + 20))
    pause = on.thermal.touch_seconds + on.thermal.placement_seconds
    assert extra[0].time == before[-1].time + pause
    # on the sphere's own cap, at the probe-centre radius, the same shank limit
    s = next(s for s in build_world(on).layout.spheres if s.label == "S1")
    for t in extra:
        assert t.kind == "sphere" and t.max_shank == before[0].max_shank
        assert np.arccos(np.clip(t.normal @ s.pole, -1, 1)) <= s.cap + 1e-12
        r = s.radius + on.probe.ball_radius_mm * 1e-3
        assert np.linalg.norm(t.target - s.centre) == pytest.approx(r, abs=1e-12)


@pytest.mark.parametrize("closing, needle", [
    ("S9", "got 'S9'"),
    ("BB", "got 'BB'"),
    ("E1", "got 'E1'"),
])
def test_a_closing_check_that_is_not_a_planned_sphere_is_refused_in_one_line(closing, needle):
    explicit = {"name": "E1", "center_mm": [650.0, -300.0, 500.0], "plan": "explicit",
                "touches": [{"sphere": "", "direction": [0.0, 0.0, 1.0], "d0_mm": 0.0,
                             "elbow": 1, "wrist": 1}]}
    sc = load_scenario("aacmm7")
    d = {"artifacts": [*sc.to_dict()["artifacts"], explicit],
         "session": {"closing_check": closing}}
    with pytest.raises(ArmcalError) as e:
        sc.replace(d, source="x.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("x.toml: session.closing_check: ") and needle in msg
    assert "(S1, S2, S3, S4, S5, S6, S7)" in msg  # the sphere artifacts it could name


def test_closing_points_are_checked_like_every_key():
    with pytest.raises(ArmcalError, match=r"x.toml: session.closing_points: expected an "
                                          r"integer in \[1, 10000\], got 0"):
        load_scenario("aacmm7").replace({"session": {"closing_check": "S1",
                                                      "closing_points": 0}}, source="x.toml")


def test_simulate_and_calibrate_with_a_closing_check_fits_one_centre(tmp_path, capsys):
    """aacmm7 with the closing check and a drift, through the CLI: one S1 centre fitted to
    both visits, and leaving S1 out (exactly, by refitting) leaves both visits out."""
    d = load_scenario("aacmm7").replace({**CLOSING, "thermal": DRIFT}).to_dict()
    for a in d["artifacts"]:
        a["n_points"] = 12 if a["type"] == "sphere" else 6
    sc, mcap, cal = tmp_path / "s.toml", tmp_path / "d.mcap", tmp_path / "c.json"
    sc.write_text(dumps_scenario(d))
    assert main(["simulate", str(sc), "--out", str(mcap)]) == 0
    csv, arts = tmp_path / "p.csv", tmp_path / "a.json"
    assert main(["export", str(mcap), "--csv", str(csv), "--artifacts", str(arts)]) == 0
    rows = [line.split(",") for line in csv.read_text().splitlines()]
    labels = [r[0] for r in rows[1:]]
    assert len(labels) == 7 * 12 + 2 * 6 + 20 and labels[-20:] == ["S1"] * 20
    assert labels.count("S1") == 32 and labels[:12] == ["S1"] * 12  # two visits
    t = np.array([float(r[rows[0].index("time_s")]) for r in rows[1:]])
    assert np.all(np.diff(t) > 0) and t[-20] - t[-21] == 65.0  # a placement's pause
    capsys.readouterr()
    assert main(["calibrate", str(mcap), "--arm", "aacmm7", "--model", "rpy", "--method", "lm",
                 "--diagnostics", "exact", "--out", str(cal)]) == 0
    assert "on 116 touches, 9 spheres" in capsys.readouterr().err
    out = json.loads(cal.read_text())
    assert sorted(out["artifacts"]) == ["BB.a", "BB.b", *(f"S{i}" for i in range(1, 8))]
    assert out["fit"]["n_touches"] == 116 and out["diagnostics"]["mode"] == "exact"
    s1 = next(x for x in out["diagnostics"]["tests"]["artifacts"] if x["subject"] == "S1")
    assert s1["rows"] == 32
    # refitted, not the linearised fallback (the problem without S1 keeps its time stamps)
    assert s1["loo_rms_um"] != s1["linear_loo_rms_um"]


def _visits(drift_k_per_h: float):
    """S1 alone on aacmm7 (20 touches), re-probed 20 times after a 30 min pause; an
    all-aluminium arm warming at ``drift_k_per_h``. Returns (result, first visit's rows,
    closing rows, per-touch temperatures [K])."""
    sc = load_scenario("aacmm7").replace({
        "artifacts": [S1], **CLOSING,
        "thermal": {"enabled": True, "expansion_ppm_per_k": [ALPHA * 1e6],
                    "drift_k_per_h": drift_k_per_h, "placement_seconds": 1800.0}})
    res = simulate_scenario(sc, 3)
    temps = np.array([t.temperature for t in touch_tasks(res.world)])
    return res, slice(0, 20), slice(20, 40), temps


def test_the_closing_visit_sees_the_arm_grown_by_alpha_dt():
    """Every link expanding by alpha dT scales the arm about its base: a probe centre read
    with the reference arm is the true one / (1 + alpha dT), so the centre fitted to the
    closing visit sits c (1/(1 + alpha dT2) - 1/(1 + alpha dT1)) from the first visit's
    (dTk the visits' mean temperatures). Tolerance: within a visit the temperature changes
    by its span, which moves single touches by up to alpha x span x |c| (1.3 um here); the
    centre fit picks up part of it depending on which directions come late."""
    res, first, last, temps = _visits(3.0)
    arm = ChainTrueArm(res.world)  # at the session's mean temperature: the reference here
    c = res.world.layout.spheres[0].centre
    tips = arm.rigid_tip(res.joints_true)
    c1, _ = fit_sphere(tips[first])
    c2, _ = fit_sphere(tips[last])
    predicted = c * (1 / (1 + ALPHA * temps[last].mean()) - 1 / (1 + ALPHA * temps[first].mean()))
    span = max(np.ptp(temps[first]), np.ptp(temps[last]))
    tol = ALPHA * span * np.linalg.norm(c)
    assert np.linalg.norm(predicted) > 20e-6 > 10 * tol  # 3 K/h over 32 min: ~26 um
    assert np.linalg.norm((c2 - c1) - predicted) < tol
    # the same with the encoders' readings: 1 arcsec read noise at ~0.7 m is ~3.4 um per
    # joint per touch, the difference of two 20-touch centres ~2 um per axis
    tm = arm.tip_from_measured(res.measured)
    m1, _ = fit_sphere(tm[first])
    m2, _ = fit_sphere(tm[last])
    assert np.linalg.norm((m2 - m1) - predicted) < 6e-6


def test_without_drift_the_two_visits_agree():
    res, first, last, temps = _visits(0.0)
    assert not np.any(temps)
    arm = ChainTrueArm(res.world)
    tips = arm.rigid_tip(res.joints_true)
    assert np.linalg.norm(fit_sphere(tips[first])[0] - fit_sphere(tips[last])[0]) < 1e-9
    tm = arm.tip_from_measured(res.measured)
    assert np.linalg.norm(fit_sphere(tm[first])[0] - fit_sphere(tm[last])[0]) < 6e-6


def test_a_plan_from_a_scenario_with_a_closing_check_is_a_valid_scenario(tmp_path):
    """``armcal plan`` makes every artifact explicit: the closing check (a planned sphere's
    re-probe) is not part of the planned file, which stays a valid scenario."""
    src, out = tmp_path / "s.toml", tmp_path / "p.toml"
    src.write_text(dumps_scenario(load_scenario("paper").replace(
        {"session": {"closing_check": "sphere"}}).to_dict()))
    assert main(["plan", str(src), "--touches", "30", "--model", "rpy", "--poses", "8",
                 "--out", str(out)]) == 0
    planned = load_scenario(out)
    assert planned.closing_artifact() is None and "session" not in planned.to_dict()
