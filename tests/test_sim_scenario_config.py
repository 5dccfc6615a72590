"""Scenario TOML: every shipped scenario loads; bad keys/values/TOML are rejected by name."""

import pytest

from armcal.calib import ArmcalError
from armcal.scenarios.schema import (
    SCENARIO_DIR,
    builtin_scenarios,
    load_scenario,
    merge,
    scenario_from_dict,
)


def test_builtin_scenarios_load_and_round_trip():
    names = builtin_scenarios()
    assert names == sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    assert {"rigid", "paper", "compliant", "multi-sphere", "complete", "complete-rich"} <= set(
        names)
    for n in names:
        sc = load_scenario(n)
        again = scenario_from_dict(sc.to_dict())
        assert again == sc and again.content_hash() == sc.content_hash()
    assert len(load_scenario("paper").artifacts) == 1
    assert len(load_scenario("multi-sphere").artifacts) == 4
    assert load_scenario("compliant").compliance.enabled
    assert load_scenario("compliant").probe.force_n == 0.2
    c = load_scenario("complete").errors
    assert c.column_tilt_deg > 0 and c.column_scale_ppm > 0
    r = load_scenario("rigid")
    assert not r.compliance.enabled and r.errors.column_tilt_deg == 0


def test_overrides_change_hash():
    sc = load_scenario("paper")
    other = sc.replace({"errors.angle_deg": 0.01})
    assert other.errors.angle_deg == 0.01 and other.content_hash() != sc.content_hash()
    assert merge({"a": {"b": 1}}, {"a.c": 2}) == {"a": {"b": 1, "c": 2}}


def test_hash_covers_only_what_differs_from_the_defaults():
    """A key the schema gains with a default changes no existing hash (so no dataset key and
    no resume); giving it another value does."""
    import dataclasses

    from armcal.scenarios import schema

    sc = load_scenario("complete")
    assert sc.content_hash() == scenario_from_dict(sc.non_default()).content_hash()
    newer = dataclasses.make_dataclass(
        "NewerProbe", [("tip_wear_um", float, dataclasses.field(default=0.0))],
        bases=(schema.ProbeConfig,), frozen=True)
    same = dataclasses.replace(sc, probe=newer(**dataclasses.asdict(sc.probe)))
    assert same.content_hash() == sc.content_hash()
    other = dataclasses.replace(sc, probe=newer(**dataclasses.asdict(sc.probe), tip_wear_um=1.0))
    assert other.content_hash() != sc.content_hash()
    assert other.non_default()["probe"]["tip_wear_um"] == 1.0
    # what differs is kept whatever its place: a field back at its default drops out
    assert "planner" not in sc.non_default() and "touches" not in sc.non_default()["artifacts"][0]
    assert sc.non_default()["probe"] == {"force_n": 0.2}  # ball_radius_mm 2.0 is the default
    assert "probe" not in sc.replace({"probe.force_n": 0.0}).non_default()


def test_a_dataset_from_before_the_schema_grew_has_todays_hash():
    """tests/data/dataset_v1_rigid_s3.mcap was written when artifacts had no ``touches`` (and
    other keys since added): its scenario has today's ``rigid`` hash."""
    import warnings
    from pathlib import Path

    from armcal.sim.dataset import IntegrityWarning, read_dataset

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrityWarning)
        old = read_dataset(Path(__file__).parent / "data" / "dataset_v1_rigid_s3.mcap")
    assert "touches" not in old.scenario["artifacts"][0]
    assert old.scenario_config().content_hash() == load_scenario("rigid").content_hash()


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


ART = '\n[[artifacts]]\nname = "S"\n'


@pytest.mark.parametrize(
    "text, pattern",
    [
        ('name = "x"\nbogus = 1\n' + ART, r"bad.toml: unknown key\(s\) bogus"),
        ("[errors]\nangel_deg = 0.1\n" + ART, r"bad.toml: errors: unknown key\(s\) angel_deg"),
        (
            "[errors]\nangle_deg = 3.0\n" + ART,
            r"errors.angle_deg: expected a number in \[0.0, 1.0\]",
        ),
        ('[errors]\nmode = "wild"\n' + ART, r"errors.mode: expected one of random, explicit, none"),
        ('[probe]\nforce_n = "lots"\n' + ART, r"probe.force_n: expected a number"),
        ("[compliance]\nenabled = 1\n" + ART, r"compliance.enabled: expected true or false"),
        ("seed = -1\n" + ART, r"bad.toml: seed: expected an integer"),
        (ART + "center_mm = [1.0, 2.0]\n", r"artifacts\[0\].center_mm: expected 3 entries"),
        (ART + 'plan = "spiral"\n', r"artifacts\[0\].plan: expected one of"),
        (ART + 'colour = "red"\n', r"artifacts\[0\]: unknown key\(s\) colour"),
        ('name = "x"\n', r"artifacts: expected at least one"),
        ('name = "x\n', r"bad.toml: not valid TOML"),
        (ART + ART, r"duplicate name"),
    ],
)
def test_bad_scenarios_are_rejected_naming_the_key(tmp_path, text, pattern):
    with pytest.raises(ArmcalError, match=pattern):
        load_scenario(_write(tmp_path, text))


def test_missing_file():
    with pytest.raises(ArmcalError, match="no_such.toml: cannot read"):
        load_scenario("no_such.toml")
