"""Registrations that leave a declaration out (tests/test_plugins.py loads each by an entry point).

As a sweep-task module it has load() but no run()."""
from __future__ import annotations

from typing import Literal

from softcli.experiments.fields import Common
from softcli.experiments.kinds.base import ExperimentKind
from softcli.rig.registry import RigEntry


class _Spec(Common):
    kind: Literal["nocolumns", "halfgallery"]


class NoColumns(ExperimentKind):
    name, title, spec, help = "nocolumns", "No columns", _Spec, "leaves out its points.csv columns"

    def build(self, exp, model):
        return []

    def execute(self, cond, ctx):
        pass

    def summarize(self, exp, points, run):
        return {}

    def plots(self, run):
        return []

    def tables(self, run):
        return ""

    def compare_metrics(self, run):
        return []


class HalfGallery(NoColumns):
    name, title, help = "halfgallery", "Half a gallery entry", "a gallery protocol without its figures"
    columns = ("condition", "point")
    gallery_file = "halfgallery.yaml"


NOT_AN_ENTRY = lambda overrides, seed, realtime, rig_config: None  # noqa: E731 - a factory, not a RigEntry
NO_HELP = RigEntry("no_help", "", lambda overrides, seed, realtime, rig_config: None)


def load(data, source, base_dir):
    raise NotImplementedError
