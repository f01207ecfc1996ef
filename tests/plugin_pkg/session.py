"""One softcli session with the lab package registered (run by tests/test_plugins.py in a subprocess).

    python tests/plugin_pkg/session.py WORKDIR

with PYTHONPATH holding a directory with the package's .dist-info (its entry points) and this folder
(the package itself). In WORKDIR: the lab rig's default config, a ramp experiment and a sweep file;
then `softcli list`, `run --dry-run`, `run`, `report`, `diagnose` (twice), `sweep` and `gallery --kind ramp`
(only the lab kind's entry), each through the CLI's own app in this one process.
Prints one JSON object: what each gave, for the test to check."""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

SHEAR = 0.04  # hidden on the lab rig


def main(work: str) -> int:
    os.chdir(work)
    Path("configs").mkdir(exist_ok=True)
    Path("configs/rig-lab.yaml").write_text(
        f"effects: {{tracker_shear: {{shear: {SHEAR}}}}}\n"
        "tracker: {rate_hz: 40, noise_mm: 0.05, noise_deg: 0.0, dropout: 0.0}\n"
        "regulator: {tau_s: 0.03, resolution_bar: 0.0}\nseed: 3\n")
    Path("lab-ramp.yaml").write_text("kind: ramp\nname: lab-ramp\nsteps: 5\np_max_bar: 1.2\ndwell_s: 0.3\n"
                                     "average_samples: 4\n")
    Path("robot-shear.yaml").write_text(f"effects: {{tracker_shear: {{shear: {SHEAR}}}}}\n")
    Path("shears.yaml").write_text("task: shear-table\nname: shears\nshears: [0.0, 0.05, -0.1]\npressure_bar: 0.8\n")

    from typer.testing import CliRunner

    from softcli.cli import app

    runner = CliRunner()
    out: dict = {}

    def call(key, *args):
        r = runner.invoke(app, list(args))
        text = r.stdout
        try:
            data = json.loads(text)
        except ValueError:
            data = None
        try:
            err = r.stderr
        except ValueError:  # an older click mixes stderr into stdout
            err = ""
        out[key] = {"code": r.exit_code, "json": data, "text": text[-2000:], "stderr": err[-2000:],
                    "error": None if r.exception is None or isinstance(r.exception, SystemExit)
                    else f"{type(r.exception).__name__}: {r.exception}"}
        return data

    call("list", "list", "--json")
    call("dry_run", "run", "lab-ramp.yaml", "--rig", "lab", "--dry-run", "--json")
    out["runs_after_dry_run"] = sorted(p.name for p in Path("results").glob("*")) if Path("results").exists() else []
    res = call("run", "run", "lab-ramp.yaml", "--rig", "lab", "--out", "results", "--no-report", "--json")
    run_dir = (res or {}).get("run_dir")
    if run_dir:
        call("report", "report", run_dir)
        out["report_files"] = sorted(p.name for p in Path(run_dir).rglob("*") if p.suffix in (".md", ".png"))
        out["run_yaml"] = Path(run_dir, "run.yaml").read_text()
        call("diagnose_shear", "diagnose", str(Path(run_dir) / "log.csv"), "--config", "robot-shear.yaml", "--json")
        call("diagnose", "diagnose", str(Path(run_dir) / "log.csv"), "--json")
    call("sweep", "sweep", "shears.yaml", "--scheduler", "none", "--out", "sweeps", "--json")
    tables = sorted(Path("sweeps").rglob("*.csv")) + sorted(Path("sweeps").rglob("*.parquet"))
    out["sweep_files"] = [str(p) for p in tables]

    from softcli.report.gallery import GALLERY

    out["gallery_entries"] = [list(e) for e in GALLERY]
    call("gallery_bad_kind", "gallery", "gallery-out", "--reduced", "--kind", "no-such-kind")
    call("gallery_cli", "gallery", "gallery-out", "--reduced", "--runs", "gallery-runs", "--kind", "ramp")
    g = json.loads(Path("gallery-out/gallery/gallery.json").read_text())
    out["gallery"] = {"figures": g["figures"], "runs": g["runs"],
                      "summary": json.loads((Path("gallery-runs") / g["runs"]["ramp"] / "summary.json").read_text())}
    print("\nSESSION " + json.dumps(out, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
