"""Any number of pressure groups in the words and styles softcli writes, and `softcli list`'s files.

At 2, 4 and 6 groups: each caption names exactly the groups drawn, in the colours they are drawn
in; every group's line differs from every other in colour, line style and marker; every series of
two groups (calibration's dual tests) has a (colour, marker) of its own, none a single group's
marker; diagnose's hint writes its pressures with one number per group.
"""
import json
import re
from types import SimpleNamespace

import pandas as pd
import pytest
from typer.testing import CliRunner

from softcli import defaults
from softcli import effects as fx
from softcli.report import interaction, stiffness, tracking
from softcli.report.style import (P_COLOUR_NAMES, P_COLOURS, P_MARKERS, P_STYLE_NAMES, P_STYLES, group_key,
                                  pair_style, pressure_style)

GROUP_COUNTS = [2, 4, 6]


def named_groups(caption: str) -> list[tuple[int, str]]:
    return [(int(i), name) for i, name in re.findall(r"p(\d+) ((?:sky )?[a-z]+)", caption)]


@pytest.mark.parametrize("n", GROUP_COUNTS)
def test_the_caption_names_each_group_in_the_colour_it_is_drawn(n):
    named = named_groups(group_key(n))
    assert [i for i, _ in named] == list(range(1, n + 1))
    for i, name in named:  # the name is that of the colour pressure_style draws group i in
        assert P_COLOURS.index(pressure_style(i - 1)["color"]) == P_COLOUR_NAMES.index(name)
    styled = group_key(n, styles=True)
    for i in range(n):
        assert f"p{i + 1} {P_COLOUR_NAMES[i]} {P_STYLE_NAMES[i]}" in styled
        assert P_STYLES.index(pressure_style(i)["ls"]) == i


@pytest.mark.parametrize("n", GROUP_COUNTS)
def test_every_report_caption_of_pressures_names_n_groups(n):
    run = SimpleNamespace(groups=n, conditions=lambda: ["circle"], log=[1], points=pd.DataFrame(columns=["configuration"]))
    captions = [p.caption for mod in (tracking, interaction, stiffness) for p in mod.plots(run)
                if "chamber pressures" in p.caption.lower()]
    assert len(captions) == 3
    for c in captions:
        assert [i for i, _ in named_groups(c)] == list(range(1, n + 1)), c


@pytest.mark.parametrize("n", GROUP_COUNTS)
def test_each_group_and_each_pair_of_groups_is_drawn_apart(n):
    singles = [(pressure_style(i)["color"], pressure_style(i)["ls"], pressure_style(i)["marker"]) for i in range(n)]
    for k in range(3):  # colour, line style and marker each differ between any two groups
        assert len({s[k] for s in singles}) == n
    pairs = [(a, b) for b in range(1, n + 1) for a in range(1, b)]
    styles = [(pair_style(a, b, n)["color"], pair_style(a, b, n)["marker"]) for a, b in pairs]
    assert len(set(styles)) == len(pairs)  # dual-34 and dual-41 of a 4-group robot no longer alike
    assert not {m for _, m in styles} & set(P_MARKERS[:n])
    assert pair_style(4, 1, n) == pair_style(1, 4, n)


def test_the_three_group_pairs_keep_the_thesis_look():
    assert [pair_style(*p, 3)["marker"] for p in ((1, 2), (2, 3), (3, 1))] == ["D", "v", "P"]
    singles = {(pressure_style(i)["color"], pressure_style(i)["marker"]) for i in range(3)}
    assert not singles & {(pair_style(*p, 3)["color"], pair_style(*p, 3)["marker"]) for p in ((1, 2), (2, 3), (1, 3))}


@pytest.mark.parametrize("n", GROUP_COUNTS + [3])
def test_diagnose_hint_writes_one_pressure_per_group(n):
    note = fx.trade_off_note("stiffness_scale", "tip_mass", n)
    tuples = re.findall(r"p = \(([^)]*)\)", note)
    assert tuples and all(len(t.split(", ")) == n for t in tuples)
    assert tuples[0].split(", ")[0] == "0.8" and set(tuples[0].split(", ")[1:]) == {"0"}
    assert fx.trade_off_note("stiffness_scale", "modulus_offset", n).count(", 0") == n - 1


def test_list_finds_yaml_here_and_the_thesis_experiments(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.yaml").write_text("kind: tracking\nname: mine\npaths:\n"
                                        "  - {name: c, shape: circle, radius_m: 0.02, z_m: 0.12, n: 4}\n")
    (tmp_path / "robot.yaml").write_text("robot: {length_m: 0.115}\n")  # a config, not an experiment
    (tmp_path / "experiments" / "thesis").mkdir(parents=True)
    (tmp_path / "experiments" / "thesis" / "tracking.yaml").write_text((tmp_path / "mine.yaml").read_text())
    local = [p.relative_to(tmp_path).as_posix() for p in defaults.local_experiments()]
    assert local == ["mine.yaml", "experiments/thesis/tracking.yaml"]
    packaged = [p.relative_to(defaults.PACKAGE_ROOT).as_posix() for p in defaults.packaged_experiments()]
    assert "experiments/tracking.yaml" in packaged and "experiments/thesis/tracking.yaml" in packaged
    assert not any(p.startswith("experiments/sweeps") for p in packaged)
    from softcli.cli import app

    res = CliRunner().invoke(app, ["list", "--json"])
    assert res.exit_code == 0, res.output
    rows = {r["file"]: r for r in json.loads(res.output[res.output.index("{"):])["experiments"]}
    assert rows[str(tmp_path / "mine.yaml")]["points"] == 4
    shadowed = rows[str(defaults.PACKAGE_ROOT / "experiments" / "thesis" / "tracking.yaml")]["where"]
    assert shadowed == "packaged (shadowed by the local file)"
    assert rows[str(defaults.PACKAGE_ROOT / "experiments" / "tracking.yaml")]["where"] == "packaged"
