"""Command-line overrides (`softcli run FILE key=value`, on every experiment command).

Each kind's default experiment is overridden with a value it does not hold, and the model the
CLI would run carries exactly that value (and the rest of the file unchanged); a bad value on the
kind's own command is refused in one line naming the dotted key, the value and what is allowed
(exit 2).
"""
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from softcli.cli import app
from softcli.config import ConfigError, read_yaml
from softcli.overrides import (apply_overrides, is_override, load_with_overrides, overrides_of, parse_override,
                               split_arguments, tags_of)

ROOT = Path(__file__).resolve().parents[1]
EXP = ROOT / "experiments"

# kind -> (its command, its default file, a good override and where the value lands, a bad one, words of the refusal)
CASES = {
    "tracking": ("track", "tracking.yaml", "paths.1.half_side_m=0.025", lambda e: e.paths[1].half_side_m, 0.025,
                 "paths.0.radius_m=-0.02", ["override paths.0.radius_m", "-0.02", "must be > 0"]),
    "stiffness": ("stiffness-test", "stiffness.yaml", "configurations.x-p1.loads_g=[1,5]",
                  lambda e: e.configurations[2].loads_g, [1.0, 5.0],
                  "configurations.0.axis=w", ["override configurations.0.axis", "'w'", "x", "y", "z"]),
    "interaction": ("interact", "interaction.yaml", "stages.2.amplitude_n=0.07", lambda e: e.stages[2].amplitude_n,
                    0.07, "stages.1.duration_s=abc", ["override stages.1.duration_s", "'abc'", "number"]),
    "holding": ("hold", "holding-line.yaml", "gains_n_m=[[1,0,0]]", lambda e: e.gains_n_m, [[1.0, 0.0, 0.0]],
                "loads_g=[0,-10]", ["override loads_g", "-10"]),
    "avoidance": ("avoid", "avoidance.yaml", "runs.0.obstacle.radius_m=0.015", lambda e: e.runs[0].obstacle.radius_m,
                  0.015, "strategies=[none,sideways]", ["override strategies", "sideways", "region"]),
    "calibration": ("run", "calibration.yaml", "refine_delta_kpa=[0,-10]", lambda e: e.refine_delta_kpa, [0.0, -10.0],
                    "pressure_step_bar=0", ["override pressure_step_bar", "0"]),
}


@pytest.mark.parametrize("kind", sorted(CASES))
def test_each_kind_takes_an_override_as_its_file_would(kind):
    _, name, good, where, expected, _, _ = CASES[kind]
    path = EXP / name
    plain = load_with_overrides(path)
    exp = load_with_overrides(path, [good], tags=["pilot"])
    assert exp.kind == kind
    assert where(exp) == expected != where(plain)
    assert overrides_of(exp) == [good] and tags_of(exp) == ["pilot"] and overrides_of(plain) == []
    # nothing else moved: the dumps differ only where the override went
    a, b = plain.model_dump(), exp.model_dump()
    key = good.split("=")[0].split(".")[0]
    assert {k: v for k, v in a.items() if k != key} == {k: v for k, v in b.items() if k != key}


@pytest.mark.parametrize("kind", sorted(CASES))
def test_each_kind_refuses_a_bad_value_naming_the_dotted_key(kind):
    command, name, _, _, _, bad, words = CASES[kind]
    args = [command, str(EXP / name), bad] if command == "run" else [command, bad]
    res = CliRunner().invoke(app, args + ["--dry-run"], catch_exceptions=False,
                             env={"COLUMNS": "200"})
    assert res.exit_code == 2, res.output
    err = res.output.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcli: error: "), res.output
    for w in words:
        assert w in err[0], (w, err[0])


def test_the_value_reads_as_yaml_and_keys_reach_lists_mappings_and_named_items():
    doc = {"kind": "tracking", "paths": [{"name": "circle", "n": 80}, {"name": "square", "n": 80}], "rig": {}}
    out, applied = apply_overrides(doc, ["paths.square.n=7", "paths[0].n=9", "rig.noise=true", "name=my run",
                                         "description=", "dwell_s=1e-1", "supervisor.window_s=2.0"])
    assert out["paths"][1]["n"] == 7 and out["paths"][0]["n"] == 9
    assert out["rig"]["noise"] is True and out["name"] == "my run" and out["description"] is None
    assert out["supervisor"] == {"window_s": 2.0}
    assert doc["paths"][1]["n"] == 80  # the document given is not changed
    assert [where for _, where in applied][:2] == [("paths", 1, "n"), ("paths", 0, "n")]
    assert parse_override("gains_n_m=[[1,0,0]]").value == [[1, 0, 0]]
    assert parse_override("start={x: 1}").value == {"x": 1}
    assert parse_override("description=a: b: c").value == "a: b: c"  # not YAML: the text itself


def test_arguments_split_into_the_file_and_the_overrides(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert split_arguments(["dwell_s=0.1"]) == (None, ["dwell_s=0.1"])
    assert split_arguments(["a.yaml", "dwell_s=0.1", "paths.0.n=3"], ["name=x=y"]) == \
        ("a.yaml", ["dwell_s=0.1", "paths.0.n=3", "name=x=y"])
    Path("odd=name.yaml").write_text("kind: tracking\n")  # a file named like an override is the file
    assert split_arguments(["odd=name.yaml", "n=1"]) == ("odd=name.yaml", ["n=1"])
    assert not is_override("../x=1.yaml") and not is_override("=3") and is_override("paths.0.n=3")
    with pytest.raises(ConfigError, match="give one experiment FILE, got 2"):
        split_arguments(["a.yaml", "b.yaml"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        split_arguments([], ["no-equals"])


def test_where_an_override_cannot_go_is_said():
    doc = {"kind": "tracking", "dwell_s": 0.3, "paths": [{"name": "circle"}]}
    for tok, words in [("paths.4.n=1", "paths has 1 item; allowed an index 0..0"),
                       ("paths.heart.n=1", "no item 'heart'; allowed an index 0..0 or a name: circle"),
                       ("dwell_s.x=1", "dwell_s is a number (0.3), not a mapping or a list")]:
        with pytest.raises(ConfigError, match="override " + tok.split("=")[0].replace(".", r"\.")) as e:
            apply_overrides(doc, [tok], "t.yaml")
        assert words in str(e.value)


# What a real run records (run.yaml's overrides and tags, the overridden experiment run, its
# fingerprint not the file's) is checked on the two concurrent runs of
# tests/test_catalog.py::test_two_concurrent_runs_both_end_up_in_the_index (one pair of runs for both).


def test_recorded_overrides_are_what_a_resume_reapplies(tmp_path):
    from softcli.experiments.runner import _record_provenance
    from softcli.overrides import recorded_overrides

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    exp = load_with_overrides(EXP / "tracking.yaml", ["dwell_s=0.2"], tags=["new", "old"])
    meta = {"tags": ["old"]}  # a resumed run's record: its tags so far
    _record_provenance(meta, None, {"experiment": {}}, 0, set(), resumed=True,
                       record={"overrides": overrides_of(exp), "tags": tags_of(exp)})
    assert meta["tags"] == ["old", "new"] and meta["overrides"] == ["dwell_s=0.2"]
    (run_dir / "run.yaml").write_text(yaml.safe_dump(meta))
    assert recorded_overrides(run_dir) == ["dwell_s=0.2"] and recorded_overrides(tmp_path) == []
