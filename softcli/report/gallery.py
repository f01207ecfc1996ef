"""The gallery: run the default protocols on the simulated rig, copy their figures to docs/gallery, and write
docs/gallery.md and docs/statistics.md from templates, so every number the pages quote is one a fresh run gave.

    from softcli.report.gallery import build_gallery
    build_gallery("docs")                  # the experiments/*.yaml protocols, as shipped (a few minutes)
    build_gallery(tmp, reduced=True)       # the same protocols cut down (few points, short dwells): a test

Also `python -m softcli.report.gallery DIR [--reduced] [--runs RUNS_DIR]`.

DIR receives gallery.md, statistics.md, gallery/*.png and gallery/gallery.json. gallery.json lists every
quoted number with the run it came from and where in that run's summary.json it is (a key path), so a
reader (and tests/test_figures.py) can check the page against the run.
"""
from __future__ import annotations

import copy
import json
import shutil
import sys
import tempfile
from pathlib import Path

from .rundata import fmt, fmt_p

__all__ = ["GALLERY", "PROTOCOL_FILES", "gallery_kinds", "reduce_experiment", "build_gallery", "main"]

REPO_EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"


def gallery_kinds() -> dict:
    """kind name -> the kind, for every registered experiment kind that declares a gallery entry
    (`gallery_file`: its protocol, an experiments/ file name or an absolute path; `gallery_figures`:
    the figures of its report copied to docs/gallery), in the kinds' listing order."""
    from ..experiments.kinds import all_kinds

    return {n: k for n, k in all_kinds().items() if getattr(k, "gallery_file", None)}


def __getattr__(name):  # the kinds' own declarations, read when asked for
    if name == "PROTOCOL_FILES":  # kind -> its protocol file
        return {n: k.gallery_file for n, k in gallery_kinds().items()}
    if name == "GALLERY":  # (kind, figure of its report, name in docs/gallery)
        return [(n, f) for n, k in gallery_kinds().items() for f in k.gallery_figures]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _protocol_file(name: str) -> Path:
    """A kind's gallery protocol: absolute as declared, else under the repository's experiments/."""
    p = Path(name)
    return p if p.is_absolute() else REPO_EXPERIMENTS / p


def reduce_experiment(kind: str, d: dict) -> dict:
    """A cut-down copy of a shipped protocol for a quick gallery: few points, short dwells, the conditions
    the pages quote kept (the circle, z-p08, 0 and the largest gain, 0 g and 20 g, three repeats): the
    dwells here, the rest by the kind's own `gallery_reduce(d)`."""
    d = copy.deepcopy(d)
    if "dwell_s" in d:
        d["dwell_s"] = min(float(d["dwell_s"]), 0.05)
    if "average_samples" in d:
        d["average_samples"] = 1
    from ..experiments.kinds import get_kind

    cut = getattr(get_kind(kind), "gallery_reduce", None)
    return cut(d) if cut is not None else d


def _get(summary: dict, path):
    v = summary
    for k in path:
        v = v[k]
    return v


class _Numbers:
    """The numbers a page quotes: each with its value, its text on the page, its run and its key path."""

    def __init__(self, runs: dict):
        self.runs = runs
        self.summaries = {k: json.loads((Path(d) / "summary.json").read_text()) for k, d in runs.items()}
        self.items: dict = {}

    def add(self, name, protocol, path, style="fmt"):
        value = _get(self.summaries[protocol], path)
        text = fmt_p(value) if style == "p" else fmt(value)
        self.items[name] = {"value": value, "text": text, "protocol": protocol, "run": Path(self.runs[protocol]).name,
                            "summary_path": list(path)}
        return text

    def text(self):
        return {k: v["text"] for k, v in self.items.items()}


def _welch_index(summary, path, load, a, b):
    rows = summary["paths"][path][load]["welch"]
    for i, w in enumerate(rows):
        if w.get("a") == a and w.get("b") == b:
            return i
    raise KeyError(f"no comparison {a} vs {b} at {path} {load}")


def _statistics_rows(N: _Numbers) -> str:
    """docs/statistics.md's side-by-side table: every comparison of the holding run, p uncorrected and Holm."""
    s = N.summaries["holding"]["paths"]
    lines = ["| load | a | b | n (a, b) | b − a [mm] | 95 % CI [mm] | df | p, uncorrected | p, Holm |",
             "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for path, loads in s.items():
        for load, v in loads.items():
            for i, w in enumerate(v.get("welch") or []):
                key = f"stat_{path}_{load}_{i}".replace("-", "_").replace(".", "_")
                base = ["paths", path, load, "welch", i]
                if w.get("tested"):
                    diff = N.add(key + "_diff", "holding", base + ["diff"])
                    lo = N.add(key + "_lo", "holding", base + ["ci_low"])
                    hi = N.add(key + "_hi", "holding", base + ["ci_high"])
                    df = N.add(key + "_df", "holding", base + ["df"])
                    p = N.add(key + "_p", "holding", base + ["p"], "p")
                    ph = N.add(key + "_ph", "holding", base + ["p_holm"], "p")
                    ci = f"[{lo}, {hi}]"
                else:
                    diff, ci, df, p, ph = fmt(w.get("diff")), "–", "–", f"not tested ({w.get('why')})", "–"
                lines.append(f"| {load[:-1]} g | {w['a']} | {w['b']} | {w['n_a']}, {w['n_b']} | {diff} | {ci} | {df} "
                             f"| {p} | {ph} |")
    return "\n".join(lines)


def _numbers(runs: dict) -> tuple[_Numbers, dict]:
    N = _Numbers(runs)
    t = {}
    t["track_rmse"] = N.add("tracking_circle_rmse_mm", "tracking", ["conditions", "circle", "rmse_mm"])
    t["track_points"] = N.add("tracking_circle_points", "tracking", ["conditions", "circle", "points"])
    g = N.summaries["stiffness"]["configurations"]["z-p08"]["gains"]
    kmax = max(g, key=float)
    t["stiff_kmax"] = kmax
    t["stiff_c0"] = N.add("stiffness_z_p08_k0_mm_per_g", "stiffness", ["configurations", "z-p08", "gains", "0",
                                                                       "compliance_mm_per_g"])
    t["stiff_cmax"] = N.add("stiffness_z_p08_kmax_mm_per_g", "stiffness",
                            ["configurations", "z-p08", "gains", kmax, "compliance_mm_per_g"])
    t["stiff_emax"] = N.add("stiffness_z_p08_kmax_expected_mm_per_g", "stiffness",
                            ["configurations", "z-p08", "gains", kmax, "expected_mm_per_g"])
    vr = _get(N.summaries["stiffness"], ["configurations", "z-p08", "gains", kmax, "variation_ratio_pct"])
    N.add("stiffness_z_p08_kmax_variation_pct", "stiffness", ["configurations", "z-p08", "gains", kmax,
                                                              "variation_ratio_pct"])
    t["stiff_vr"] = f"{abs(vr):.0f} % {'stiffer' if vr < 0 else 'softer'}"
    N.items["stiffness_z_p08_kmax_variation_pct"]["text"] = t["stiff_vr"]
    for st in N.summaries["interaction"]["stages"]:
        key = st.replace("-", "_")
        t[f"{key}_c"] = N.add(f"interaction_{key}_mm_per_n", "interaction", ["stages", st, "compliance_mm_per_n"])
        t[f"{key}_e"] = N.add(f"interaction_{key}_expected_mm_per_n", "interaction",
                              ["stages", st, "expected_mm_per_n"])
    t["stages"] = ", ".join(f"{st.split('-')[-1]} {t[st.replace('-', '_') + '_c']} mm/N (expected "
                            f"{t[st.replace('-', '_') + '_e']})" for st in N.summaries["interaction"]["stages"])
    h = N.summaries["holding"]["paths"]["line"]
    gains = list(h["20g"]["rmse_mm"])
    k0, kh = gains[0], gains[-1]
    t["k0"], t["kh"] = k0, kh
    t["hold20_k0"] = N.add("holding_line_20g_k0_rmse_mm", "holding", ["paths", "line", "20g", "rmse_mm", k0])
    t["hold20_kh"] = N.add("holding_line_20g_khigh_rmse_mm", "holding", ["paths", "line", "20g", "rmse_mm", kh])
    t["hold0_k0"] = N.add("holding_line_0g_k0_rmse_mm", "holding", ["paths", "line", "0g", "rmse_mm", k0])
    i = _welch_index(N.summaries["holding"], "line", "20g", k0, kh)
    base = ["paths", "line", "20g", "welch", i]
    t["hold20_diff"] = N.add("holding_line_20g_diff_mm", "holding", base + ["diff"])
    t["hold20_lo"] = N.add("holding_line_20g_ci_low_mm", "holding", base + ["ci_low"])
    t["hold20_hi"] = N.add("holding_line_20g_ci_high_mm", "holding", base + ["ci_high"])
    t["hold20_ph"] = N.add("holding_line_20g_p_holm", "holding", base + ["p_holm"], "p")
    t["hold20_p_phrase"] = f"p {t['hold20_ph']}" if t["hold20_ph"].startswith("<") else f"p = {t['hold20_ph']}"
    t["hold_n"] = N.add("holding_line_20g_n", "holding", base + ["n_a"])
    t["hold_family"] = N.add("holding_line_20g_family", "holding", base + ["family"])
    conds = N.summaries["avoidance"]["conditions"]
    t["avoid_none_moved"] = N.add("avoidance_circle_none_moved_mm", "avoidance",
                                  ["conditions", "circle-none", "obstacle_displacement_mm"])
    t["avoid_region_moved"] = N.add("avoidance_circle_region_moved_mm", "avoidance",
                                    ["conditions", "circle-region", "obstacle_displacement_mm"])
    t["avoid_region_out"] = N.add("avoidance_circle_region_rmse_outside_mm", "avoidance",
                                  ["conditions", "circle-region", "rmse_outside_region_mm"])
    if "circle-full" in conds:
        t["avoid_full_out"] = N.add("avoidance_circle_full_rmse_outside_mm", "avoidance",
                                    ["conditions", "circle-full", "rmse_outside_region_mm"])
    else:
        t["avoid_full_out"] = "–"
    t["stat_table"] = _statistics_rows(N)
    return N, t


GALLERY_MD = """# Gallery: what a softcli run gives you

<!-- Written by `python -m softcli.report.gallery docs` (softcli.report.gallery.build_gallery) from fresh runs:
     edit the template in softcli/report/gallery.py, not this file. Every number below is in
     gallery/gallery.json with the run and the summary.json key it came from. -->

Every experiment ends with a report: figures, a `report.md` with the metrics as tables, and the same
tables as `tables/*.csv` and LaTeX `tables/*.tex` (booktabs), written into the run directory from its
recorded data alone (`run.yaml`, `points.csv`, `log.csv`, `summary.json`), so a run copied from another
machine reports the same. The figures below come from the shipped experiments on the simulated rig{reduced_note}:

```sh
softcli track              --out /tmp/g     # experiments/tracking.yaml
softcli run experiments/calibration.yaml --out /tmp/g
softcli stiffness-test     --out /tmp/g
softcli interact           --out /tmp/g
softcli hold               --out /tmp/g     # experiments/holding-line.yaml
softcli avoid              --out /tmp/g
```

`softcli report RUN_DIR --format pdf --format png --dpi 600` rebuilds a report at any time, and
`softcli report RUN_A RUN_B --out DIR --label nominal --label calibrated` overlays runs (nominal vs
calibrated model, law A vs law B) in DIR without touching either run, the legends carrying your labels.

Every figure follows one house style, made for a paper: one column (3.5 in) or two (7 in) wide, 8 pt text
(9 pt titles) at that size, the Okabe–Ito colour-blind-safe palette with distinct line styles and markers
as well, a unit on every axis; PDF and SVG are vectors, PNG is 300 dpi or more. Positions are in mm in the
robot's base frame with +z pointing down from the clamp (the robot hangs); desired paths vermillion
dashed, measured blue, model green dotted; chamber pressures p1 vermillion (solid, circles), p2 blue
(dashed, squares), p3 green (dotted, triangles), the thesis's red, blue and green.

## Trajectory tracking

![tracking-circle](gallery/tracking-circle.png)

The circle ({track_points} waypoints, IK per point, open loop) in 3D, top and side views: desired, measured
and the model's IK solution, and the error along the path: RMSE {track_rmse} mm, the simulated tracker's
noise floor.

![tracking-centreline](gallery/tracking-centreline.png)

The model's centreline at the commanded pressures of eight waypoints, from the clamp to the tip.
Tracking and holding reports also draw the tip compliance ellipsoids along the path.

## Bending calibration

![calibration-angles](gallery/calibration-angles.png)

Bending angle against pressure for each chamber group alone and each neighbouring pair, measured
(open markers) and the model (lines), with the error below; angles past 180° are unfolded. A `softcli
calibrate` run adds the identified E(p) points, the fit, and tracking before and after, said as
"better" or "worse".

## Directional stiffness

![stiffness-deflection](gallery/stiffness-deflection.png)

Deflection against load per commanded gain for each configuration; the slopes are the compliances of
the thesis's tables 5–6 (report.md has them as tables, with the variation ratios and n).

![stiffness-compliance](gallery/stiffness-compliance.png)

Compliance per gain, measured (solid) beside what the controller aims at, (K_nat + K_d)⁻¹ (dashed), and
below, the change against k = 0. On z-p08, k = 0 gives {stiff_c0} mm/g and k = {stiff_kmax} N/m gives
{stiff_cmax} mm/g (expected {stiff_emax}), {stiff_vr}.

![stiffness-settling](gallery/stiffness-settling.png)

Tip displacement while the loads are stepped; each gain carries its own loads (they scale with the gain),
listed in the legend and marked on its line.

## Active interaction

![interaction-time](gallery/interaction-time.png)

A fixed pose with stiffness in one axis at a time, pushed along that axis: applied force, tip
displacement and chamber pressures over time per stage. Compliance along the pushed axis: {stages}.

## Trajectory holding under load

![holding-line-20g](gallery/holding-line-20g.png)

The line under a 20 g load along +x: the measured path per stiffening gain k_x against the desired one
and the unloaded baseline.

![holding-line-rmse](gallery/holding-line-rmse.png)

RMSE per gain and load (bars: mean ± std, dots: each repeat), marked with Welch's t-test against k = 0,
Holm-corrected for the comparisons at that load, and the per-waypoint error distributions. Under 20 g,
{k0} tracks with {hold20_k0} mm RMSE and {kh} with {hold20_kh} mm: a difference of {hold20_diff} mm, 95 %
CI [{hold20_lo}, {hold20_hi}] mm, {hold20_p_phrase} after Holm's correction over the {hold_family}
comparisons at 20 g (n = {hold_n} repeats per gain). Unloaded, {k0} gives {hold0_k0} mm. [statistics.md](statistics.md) explains the
tests and shows every comparison uncorrected and corrected.

![holding-line-pressures](gallery/holding-line-pressures.png)

The chamber pressures at the lowest and the highest gain, one panel each: p2 and p3 stay apart by line
style and marker even where they are equal.

## Obstacle avoidance

![avoidance-circle](gallery/avoidance-circle.png)

The circle past a movable cylinder without regulation, with region-gated softening and with
full-path softening: the obstacle before (dashed) and after (grey), the robot's outer contour
(green) and the measured path. Unregulated, the robot pushes the obstacle {avoid_none_moved} mm (the
seed saw 8–10 mm); region-gated softening moves it {avoid_region_moved} mm and tracks outside the region with {avoid_region_out} mm RMSE against {avoid_full_out} mm for full-path
softening (the seed's Fig. 41).
"""

STATISTICS_MD = """# Statistics in softcli reports

<!-- Written by `python -m softcli.report.gallery docs` from a fresh holding run: edit the template in
     softcli/report/gallery.py, not this file. -->

A trajectory-holding run repeats each (path, load, gain) condition n times and reports the tracking RMSE of
each repeat. The report compares the gains pairwise (`softcli.analysis.metrics.welch_pairs`):

- **Test.** Welch's t-test on the per-repeat RMSE (unequal variances; Welch–Satterthwaite degrees of
  freedom, reported as df). It is the same test as `scipy.stats.ttest_ind(a, b, equal_var=False)`.
- **Correction for multiplicity: Holm.** The p-values are Holm-adjusted (Holm 1979, step-down Bonferroni),
  which controls the family-wise error rate at 5 %. The family is every pair of gains at one path and one
  load (5 gains: 10 tests). Sort the m p-values; multiply the i-th smallest by m − i + 1; carry the running
  maximum; cap at 1. Example: p = 0.01, 0.04, 0.03, 0.005 become 0.03, 0.06, 0.06, 0.02.
- **Effect size.** The difference of the mean RMSE, b − a, in mm, with its 95 % Welch confidence interval
  (mean difference ± t(0.975, df) × standard error). Negative: gain b tracks better. The interval is per
  comparison (not adjusted); it says how large the difference is, the corrected p how surprising it is.
- **When there is no test.** A pair is tested only when each gain has at least n = 3 repeats (with 2, a
  group's variance has one degree of freedom and the test's df can fall to 1) and the repeats spread; the
  table then says "not tested (n < 3 per group)" instead of a p-value. With n = 3 the test only sees large
  effects: a "n.s." is not evidence that two gains track alike.
- **n in every table.** Each report table states its n (repeats, points, samples or steps).

Figures mark each gain against the first with the Holm-corrected result: `*` p < 0.05, `**` p < 0.01,
`***` p < 0.001, `n.s.`, or `n<3`.

## Uncorrected and corrected, side by side

Every comparison of the gallery's holding run (`experiments/holding-line.yaml`{reduced_note}: the line under
a pulley load along +x, n repeats per gain). Among many tests some uncorrected p-values fall under 0.05 by
chance alone (with 10 tests at one load and no real difference, the chance that at least one does is about
40 %); Holm's correction keeps that chance at 5 %. Compare the last two columns.

{stat_table}
"""


def _run_protocols(work: Path, reduced: bool, kinds=None) -> dict:
    from ..experiments.runner import run_experiment
    from ..experiments.spec import experiment_from_dict
    import yaml

    runs = {}
    for kind, k in gallery_kinds().items():
        if kinds is not None and kind not in kinds:
            continue
        src, fname = _protocol_file(k.gallery_file), k.gallery_file
        d = yaml.safe_load(src.read_text())
        if reduced:
            d = reduce_experiment(kind, d)
        exp = experiment_from_dict(d, str(src))
        res = run_experiment(exp, str(src), out=str(work), progress=False, report=False)
        if res["status"] != "complete":
            raise RuntimeError(f"gallery: {fname} did not complete ({res['status']})")
        runs[kind] = Path(res["run_dir"])
    return runs


def build_gallery(out_dir, reduced: bool = False, runs_dir=None, formats=("png",), dpi: int = 300,
                  kinds=None) -> dict:
    """Run the protocols, build their reports, and write out_dir/gallery.md, out_dir/statistics.md,
    out_dir/gallery/*.png and out_dir/gallery/gallery.json. Returns gallery.json's content.

    reduced: cut-down protocols (reduce_experiment), for a test. runs_dir: keep the runs there (default: a
    temporary directory, removed at the end). kinds: only the gallery entries of these kinds (their
    figures and gallery.json; the two pages, which quote the shipped protocols' numbers, only when
    every kind they quote was run)."""
    from . import build_report

    out_dir = Path(out_dir)
    gal = out_dir / "gallery"
    gal.mkdir(parents=True, exist_ok=True)
    tmp = None
    if runs_dir is None:
        tmp = tempfile.mkdtemp(prefix="softcli-gallery-")
        work = Path(tmp)
    else:
        work = Path(runs_dir)
        work.mkdir(parents=True, exist_ok=True)
    try:
        runs = _run_protocols(work, reduced, kinds)
        for d in runs.values():
            build_report(d, formats=tuple(dict.fromkeys(("png", *formats))), dpi=dpi)
        for old in gal.glob("*.png"):
            old.unlink()
        figures = []
        for kind, name in [(n, f) for n, k in gallery_kinds().items() for f in k.gallery_figures if n in runs]:
            src = runs[kind] / "figures" / f"{name}.png"
            if src.exists():
                shutil.copyfile(src, gal / f"{name}.png")
                figures.append(f"gallery/{name}.png")
        numbers = {}
        if kinds is None:  # every gallery entry was run: the pages (their numbers are the shipped protocols')
            N, t = _numbers(runs)
            note = " (reduced for a test: fewer points and conditions)" if reduced else ""
            gallery_md = GALLERY_MD.format(reduced_note=note, **t)
            stats_md = STATISTICS_MD.format(reduced_note=note, **t)
            (out_dir / "gallery.md").write_text(gallery_md)
            (out_dir / "statistics.md").write_text(stats_md)
            numbers = N.items
        data = {"reduced": bool(reduced), "figures": figures, "numbers": numbers,
                "runs": {k: Path(v).name for k, v in runs.items()}}
        (gal / "gallery.json").write_text(json.dumps(data, indent=1, default=float) + "\n")
        return data | {"run_dirs": {k: str(v) for k, v in runs.items()}} if runs_dir is not None else data
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def main(argv=None) -> int:
    """`python -m softcli.report.gallery DIR [--reduced] [--runs RUNS_DIR]`."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m softcli.report.gallery",
                                 description="Regenerate the gallery (figures, gallery.md, statistics.md) from fresh "
                                             "simulated runs.")
    ap.add_argument("dir", help="where gallery.md, statistics.md and gallery/ go (the repository's docs/)")
    ap.add_argument("--reduced", action="store_true", help="cut-down protocols (quick; for tests)")
    ap.add_argument("--runs", default=None, help="keep the runs in this directory")
    a = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    data = build_gallery(a.dir, reduced=a.reduced, runs_dir=a.runs)
    print(f"{Path(a.dir) / 'gallery.md'}: {len(data['figures'])} figures, {len(data['numbers'])} numbers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
