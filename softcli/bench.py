"""`softcli bench`: medians of the solver's and the control loop's timings, with a plain-scipy
baseline of the same problems timed in the same run, so that ratios survive a noisy machine.

Each figure is measured in `runs` independent runs; a run's figure is the median over its
samples; the reported figure is the median over runs (the spread is reported beside it).
"""
from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["machine_string", "circle", "control_step", "law_step_timer", "rig_figures", "multiseg_figures", "run_bench",
           "format_table"]


def machine_string() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


def circle(radius_m: float, z_m: float, n: int = 80) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.c_[radius_m * np.cos(th), radius_m * np.sin(th), np.full(n, z_m)]


def _timed(fn, items):
    ts = np.empty(len(items))
    for i, it in enumerate(items):
        t0 = time.perf_counter()
        fn(it)
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts))


def _samples(fn, items) -> np.ndarray:
    """Seconds of each fn(item)."""
    ts = np.empty(len(items))
    for i, it in enumerate(items):
        t0 = time.perf_counter()
        fn(it)
        ts[i] = time.perf_counter() - t0
    return ts


def _timed_split(model, fn, items):
    """(median API time, median time inside the forward kernel) [s] of model.forward calls."""
    ts = np.empty(len(items))
    ks = np.empty(len(items))
    for i, it in enumerate(items):
        t0 = time.perf_counter()
        fn(it)
        ts[i] = time.perf_counter() - t0
        ks[i] = model._kernel_s
    return float(np.median(ts)), float(np.median(ks)), float(np.median(ts - ks))


def _baseline_params(cfg):
    """The same robot for softcli.baseline (plain dict, SI), or None if it cannot express it."""
    from .baseline import default_params

    layout = cfg.chamber_layout()
    radii = {rc for g in layout for (_, _, rc) in g}
    if cfg.modulus.law != "tanh" or len(radii) > 1 or cfg.modulus.pressure != "max" or cfg.effects:
        return None
    p = default_params()
    rb, m = cfg.robot, cfg.modulus
    p.update(length_m=rb.length_m, outer_radius_m=rb.outer_radius_m, lumen_radius_m=rb.lumen_radius_m,
             density_kg_m3=rb.density_kg_m3, poisson_ratio=rb.poisson_ratio,
             gravity_m_s2=tuple(rb.gravity_m_s2), pressure_max_bar=rb.pressure_max_bar,
             chamber_radius_m=radii.pop() if radii else 0.0,
             chambers=[(x, y) for g in layout for (x, y, _) in g],
             chamber_group=[k for k, g in enumerate(layout) for _ in g],
             a_kpa=m.a_kpa, b_kpa=m.b_kpa, c=m.c, d_per_bar=m.d_per_bar, delta_kpa=m.delta_kpa)
    return p


def control_step(model, p_ref, K_d, p_meas):
    """One step of docs/model.md's virtual-spring law (the seed's): compliance, target update, IK.

    F_d = K_d (p_m - p_r); dp = C_ff F_d; p* = p_r - dp; P* = IK(p*). Returns the pressures.
    """
    fr = model.forward(model.last_ik_pressures_bar, compliance=True)
    F_d = K_d @ (p_meas - p_ref)
    target = p_ref - fr.compliance[:3, :3] @ F_d
    return model.inverse(target).pressures_bar


def law_step_timer(model, p_ref, K_d, meas, law):
    """Median seconds of one ComplianceController.step of `law` holding p_ref with gains K_d while the
    "measured" tip wanders (meas), the known tip load zero (the adaptive law's integrator and IK path)."""
    from .control import ComplianceController

    ctl = ComplianceController(model, law=law)
    ctl.set_reference(p_ref, np.diag(K_d))
    zero = np.zeros(3)
    state = {"t": 0.0}

    def one(pm):
        state["t"] += 0.025
        ctl.observe_load(zero)
        ctl.step(pm, ctl.P_cmd, state["t"])

    for pm in meas[:5]:  # warm starts and first-tick paths outside the timing
        one(pm)
    return _timed(one, meas)


def _cli_seconds(args, repeats=5):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "softcli", *args], capture_output=True, check=False)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


_TOP_IMPORT = re.compile(r"import time:\s+\d+ \|\s+(\d+) \| (\S+)$")  # one space: a top-level import


def cli_import_profile(args) -> dict:
    """One more start of `softcli ARGS` under `python -X importtime`: the seconds of its top-level
    imports (each with what it imports), the part that is numba's (its import and the registries
    its compiler context imports at the first kernel call), and the eight largest. Imports run
    slower under -X importtime than without: it is a profile, not a timing."""
    out = subprocess.run([sys.executable, "-X", "importtime", "-m", "softcli", *args],
                         capture_output=True, text=True, check=False)
    tops: dict[str, float] = {}
    for line in out.stderr.splitlines():
        m = _TOP_IMPORT.match(line)
        if m:
            tops[m.group(2)] = tops.get(m.group(2), 0.0) + int(m.group(1)) * 1e-6
    numba = sum(v for k, v in tops.items()
                if k.split(".")[0] in ("numba", "llvmlite") or k == "softcli.core.kernels")
    top = sorted(tops.items(), key=lambda kv: -kv[1])[:8]
    return {"total_s": sum(tops.values()), "numba_s": numba, "top": [[k, v] for k, v in top]}


def rig_figures(quick: bool = False) -> dict:
    """Wall time of the 25 s interaction protocol (1 kHz loop) on the simulated rig, and the
    Aurora client's sustained pose rate against the emulator over a real pty."""
    import tempfile

    from .experiments.runner import run_experiment
    from .experiments.spec import load_experiment
    from .rig.aurora import AuroraClient
    from .rig.aurora_emulator import serve_aurora

    exp = load_experiment(Path(__file__).resolve().parents[1] / "experiments" / "interaction.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_experiment(exp, None, out=tmp, progress=False, report=False)
        wall = time.perf_counter() - t0
    sim_s = sum(st.duration_s + 0.5 for st in exp.stages)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    srv, _ = serve_aurora(lambda t: (np.array([0.0, 0.0, 115.0]), q))
    try:
        with AuroraClient(srv.path) as cl:
            cl.next_frame()
            n, t0 = 0, time.perf_counter()
            frames = []
            while time.perf_counter() - t0 < (1.0 if quick else 3.0):
                frames.append(cl.next_frame().frame)
                n += 1
            rate = n / (time.perf_counter() - t0)
            gaps = int(np.sum(np.diff(frames) != 1))
    finally:
        srv.close()
    return {"interaction_25s_wall_s": wall, "interaction_sim_s": sim_s, "aurora_pose_hz": rate,
            "aurora_frame_gaps": gaps}


def _median_runs(figs: dict) -> tuple[dict, dict]:
    """{key: median over runs}, {key: [min, max]} of per-run figures (None where none was taken)."""
    out, spread = {}, {}
    for k, v in figs.items():
        out[k] = float(np.median(v)) if v else None
        if v:
            spread[k] = [float(np.min(v)), float(np.max(v))]
    return out, spread


def multiseg_figures(runs: int = 5, quick: bool = False, say=lambda m: None) -> dict:
    """The multi-segment solves (docs/multisegment.md) beside the single-segment ones of the same
    run: the warm forward of 1, 2 and 3 segments (MultiSegModel; configs/robot.yaml's robot,
    robot-2seg.yaml, robot-3seg.yaml) along a smooth pressure path, each segment's pressures
    following the single-segment path; the warm two- and three-segment inverse (numba,
    least pressure and least change) along the tips of a smooth path; the same two-segment path
    by the scipy inverse (BVLS + SLSQP, method="scipy": the plain-scipy baseline). Each figure is
    a run's median; the forward ratios are taken within each run (the single-segment path and the
    S-segment one timed in turn, three times each), then their median over runs. Empty when the
    configs are not found."""
    from .defaults import resolve
    from .model import RobotModel
    from .multiseg import MultiSegModel, load_multiseg_config

    paths = {S: resolve(f"configs/robot-{S}seg.yaml", note=False) for S in (2, 3)}
    if None in paths.values():
        return {}
    single = RobotModel()
    models = {1: MultiSegModel(single.cfg), 2: MultiSegModel(load_multiseg_config(paths[2])),
              3: MultiSegModel(load_multiseg_config(paths[3]))}
    n = 40 if quick else 200
    s = np.linspace(0, 2 * np.pi, n)
    path = np.c_[0.4 + 0.3 * np.sin(s), 0.3 + 0.2 * np.cos(s), 0.1 + 0.1 * np.sin(2 * s)]
    m = 20 if quick else 80
    u = np.linspace(0, 2 * np.pi, m)
    ik_paths = {S: np.array([0.3 + 0.15 * np.sin(u + k) for k in range(3 * S)]).T * np.tile([1.0, 0.6, 0.2], S)
                for S in (2, 3)}
    tips = {S: np.array([models[S].forward(P, warm=False).tip for P in ik_paths[S]]) for S in (2, 3)}
    single_tips = np.array([single.forward(P, warm=False).tip for P in ik_paths[2][:, :3]])
    n_scipy = 3 if quick else 8
    keys = ["ms_single_fk_us", "ms_fk_1_us", "ms_fk_2_us", "ms_fk_3_us", "ratio_ms_fk_1", "ratio_ms_fk_2",
            "ratio_ms_fk_3", "ms_single_ik_us", "ms_ik_2_us", "ms_ik_2_change_us", "ms_ik_3_us", "ms_ik_2_cold_us",
            "ms_ik_2_scipy_us", "ratio_ms_ik_2_scipy", "ratio_ms_ik_2_single"]
    figs: dict[str, list] = {k: [] for k in keys}
    for S, mo in models.items():  # load the kernels outside the timings
        mo.forward(np.tile(path[0], S), compliance=True)
        if S > 1:
            mo.inverse(tips[S][0])
    for run in range(runs):
        say(f"bench: multi-segment, run {run + 1}/{runs}")
        t1s = []
        for S, mo in models.items():
            # the single-segment path and the S-segment one timed in turn, three times each (the
            # load of a shared machine moves both alike), each call's time a sample
            Ps = np.tile(path, S)
            ts1, tsS = [], []
            for _ in range(3):
                single.reset()
                single.forward(path[0])
                ts1.append(_samples(lambda p: single.forward(p), path))
                mo.reset()
                mo.forward(Ps[0])
                tsS.append(_samples(lambda p: mo.forward(p), Ps))
            t1s.append(float(np.median(ts1)))
            figs[f"ms_fk_{S}_us"].append(float(np.median(tsS)) * 1e6)
            figs[f"ratio_ms_fk_{S}"].append(float(np.median(tsS)) / (S * t1s[-1]))
        figs["ms_single_fk_us"].append(float(np.median(t1s)) * 1e6)
        single.reset()
        single.inverse(single_tips[0])
        ts = _timed(lambda q: single.inverse(q), list(single_tips[1:]))
        figs["ms_single_ik_us"].append(ts * 1e6)
        for S in (2, 3):
            mo = models[S]
            mo.reset()
            mo.inverse(tips[S][0])
            figs[f"ms_ik_{S}_us"].append(_timed(lambda q: mo.inverse(q), list(tips[S][1:])) * 1e6)
        two = models[2]
        two.reset()
        two.inverse(tips[2][0], objective="change")
        figs["ms_ik_2_change_us"].append(_timed(lambda q: two.inverse(q, objective="change"), list(tips[2][1:])) * 1e6)
        figs["ms_ik_2_cold_us"].append(_timed(lambda q: two.inverse(q, warm=False), list(tips[2][1:n_scipy + 1])) * 1e6)
        figs["ratio_ms_ik_2_single"].append(figs["ms_ik_2_us"][-1] / figs["ms_single_ik_us"][-1])
        if run < 2:  # tens of ms per call: two runs are enough for its median
            two.reset()
            two.inverse(tips[2][0], method="scipy")
            tsc = _timed(lambda q: two.inverse(q, method="scipy"), list(tips[2][1:n_scipy + 1]))
            figs["ms_ik_2_scipy_us"].append(tsc * 1e6)
            figs["ratio_ms_ik_2_scipy"].append(tsc * 1e6 / figs["ms_ik_2_us"][-1])
    out, spread = _median_runs(figs)
    out["ms_spread"] = spread
    out["ms_notes"] = {
        "ms_fk_S_us": "warm MultiSegModel.forward of S segments along the bench's 200-point pressure path "
                      "(every segment's groups on it); ratio_ms_fk_S = ms_fk_S_us / (S x the single-segment "
                      "RobotModel.forward of the same path, timed in turn with it in the same run; target <= 1.2)",
        "ms_ik_S_us": "warm MultiSegModel.inverse (numba, least pressure) along the tips of an 80-point pressure "
                      "path of S segments (target for 2: <= 100 us); ms_ik_2_change_us: least change; "
                      "ms_ik_2_cold_us: warm=False (the cold start and a start from the last answer)",
        "ms_ik_2_scipy_us": "the same two-segment path by method='scipy' (BVLS then SLSQP around the kernels); "
                            "ratio_ms_ik_2_scipy = its time over the numba one's",
        "ms_single_ik_us": "RobotModel.inverse along the tips of the first segment's pressures of the same path; "
                           "ratio_ms_ik_2_single = ms_ik_2_us over it",
    }
    return out


def run_bench(config=None, runs: int = 5, quick: bool = False, progress: bool = True) -> dict:
    """Every figure of `softcli bench` (docs/interfaces.md's JSON plus spreads and notes), medians over runs.

    Long because it is a flat list of measurements, each a few lines (its inputs, the timed call,
    its median); they share the model, the pressure sets and the run loop.
    """
    # long: the reason is the docstring's last paragraph
    import numba

    from .baseline import baseline_forward, baseline_ik
    from .model import RobotModel

    say = (lambda m: print(m, file=sys.stderr, flush=True)) if progress else (lambda m: None)
    model = RobotModel.from_file(config)
    G = model.n_groups
    if G != 3:
        from .errors import InputError

        raise InputError(f"bench: the benchmark trajectories are for 3 pressure groups; this config has {G}")
    bparams = _baseline_params(model.cfg)
    n = 40 if quick else 200
    rng = np.random.default_rng(0)
    # a smooth pressure path (what a trajectory asks of the forward solver) and random cold poses
    s = np.linspace(0, 2 * np.pi, n)
    path = np.c_[0.4 + 0.3 * np.sin(s), 0.3 + 0.2 * np.cos(s), 0.1 + 0.1 * np.sin(2 * s)]
    cold = rng.uniform(0, 1.2, size=(n, 3))
    spec_circle = circle(0.03, 0.11)
    reach_circle = circle(0.03, 0.12)
    K_d = np.diag([5.0, 5.0, 0.0])

    model.forward(path[0], compliance=True)  # compile / load kernels outside the timings
    model.inverse(spec_circle[0], warm=False)
    model.forward_batch(path[:8])
    figs: dict[str, list] = {k: [] for k in (
        "fk_us", "fk_kernel_us", "fk_python_us", "fk_same_us", "fk_cold_us", "compliance_us", "ik_us", "ik_reachable_us", "control_step_us",
        "law_seed_step_us", "law_observer_step_us", "law_adaptive_step_us",
        "baseline_fk_us", "baseline_fk_cold_us", "baseline_ik_us", "batch_fk_per_s", "batch_fk_random_per_s")}
    for run in range(runs):
        say(f"bench: run {run + 1}/{runs}")
        model.reset()
        model.forward(path[0])
        api, ker, py = _timed_split(model, lambda p: model.forward(p), path)
        figs["fk_us"].append(api * 1e6)
        figs["fk_kernel_us"].append(ker * 1e6)
        figs["fk_python_us"].append(py * 1e6)
        figs["fk_same_us"].append(_timed(lambda p: model.forward(path[-1]), path) * 1e6)
        figs["fk_cold_us"].append(_timed(lambda p: model.forward(p, warm=False), cold) * 1e6)
        model.forward(path[0])
        figs["compliance_us"].append(_timed(lambda p: model.forward(p, compliance=True), path) * 1e6)
        model.inverse(spec_circle[0], warm=False)
        figs["ik_us"].append(_timed(lambda q: model.inverse(q), list(spec_circle) * 2) * 1e6)
        model.inverse(reach_circle[0], warm=False)
        figs["ik_reachable_us"].append(_timed(lambda q: model.inverse(q), list(reach_circle) * 2) * 1e6)
        # control loop: hold the reachable circle's first point while a "measured" tip wanders
        p_ref = reach_circle[0]
        model.inverse(p_ref, warm=False)
        meas = p_ref + 1e-3 * rng.standard_normal((n, 3))
        figs["control_step_us"].append(_timed(lambda pm: control_step(model, p_ref, K_d, pm), meas) * 1e6)
        # the same hold through ComplianceController.step, per law (the adaptive one within 1.3x the observer's)
        for law in ("seed", "observer", "adaptive"):
            figs[f"law_{law}_step_us"].append(law_step_timer(model, p_ref, K_d, meas, law) * 1e6)
        # batch: an ordered grid sweep (identification) and random sets, all cores
        B = 4000 if quick else 40000
        k = int(round(B ** (1 / 3))) + 1
        grid = np.stack(np.meshgrid(*[np.linspace(0, 1.5, k)] * 3, indexing="ij"), -1).reshape(-1, 3)[:B]
        t0 = time.perf_counter()
        model.forward_batch(grid)
        figs["batch_fk_per_s"].append(len(grid) / (time.perf_counter() - t0))
        rnd = rng.uniform(0, 1.5, size=(B // 4, 3))
        t0 = time.perf_counter()
        model.forward_batch(rnd)
        figs["batch_fk_random_per_s"].append(len(rnd) / (time.perf_counter() - t0))
        # the plain-scipy baseline of the same problems, "as a user would write it"
        if bparams is not None:
            nb = 5 if quick else 12
            st = {"m0": None}

            def bwarm(p):
                st["m0"] = baseline_forward(p, bparams, m0_guess=st["m0"])["m0"]

            figs["baseline_fk_us"].append(_timed(bwarm, path[: nb * 4 : 4]) * 1e6)
            figs["baseline_fk_cold_us"].append(_timed(lambda p: baseline_forward(p, bparams), cold[:nb]) * 1e6)
            if run < 2:  # a second per call: two runs are enough for its median
                figs["baseline_ik_us"].append(_timed(lambda q: baseline_ik(q, bparams), reach_circle[: 3 if quick else 5]) * 1e6)
    out = {}
    spread = {}
    for k, v in figs.items():
        if v:
            out[k] = float(np.median(v))
            spread[k] = [float(np.min(v)), float(np.max(v))]
        else:
            out[k] = None
    out["ratio_fk_baseline"] = (out["baseline_fk_us"] / out["fk_us"]) if out["baseline_fk_us"] else None
    out["ratio_ik_baseline"] = (out["baseline_ik_us"] / out["ik_reachable_us"]) if out["baseline_ik_us"] else None
    if out["control_step_us"]:
        out["control_loop_hz"] = 1e6 / out["control_step_us"]
    if out.get("law_observer_step_us") and out.get("law_adaptive_step_us"):
        out["ratio_adaptive_observer_step"] = out["law_adaptive_step_us"] / out["law_observer_step_us"]
    out.update(multiseg_figures(runs, quick, say))
    say("bench: simulated rig and serial path")
    out.update(rig_figures(quick))
    say("bench: command-line start-up")
    out["help_s"] = _cli_seconds(["--help"])
    out["fk_cli_s"] = _cli_seconds(["fk", "0.5", "0", "0"])
    out["fk_cli_imports"] = cli_import_profile(["fk", "0.5", "0", "0"])
    out["machine"] = machine_string()
    out["threads"] = numba.get_num_threads()
    out["steps"] = model.steps
    out["runs"] = runs
    out["spread"] = spread
    out["notes"] = {
        "fk_kernel_us": "time inside the numba forward kernel of the fk_us calls; fk_python_us: the rest "
                        "of each call (validation, buffers, the result), median of the per-call differences",
        "fk_same_us": "the same pressures again: one integration without tangents confirms the stored answer",
        "ik_us": "80-point circle r=30 mm at z=0.11 m (docs/protocols.md); under docs/model.md's defaults it is "
                 "3.6-7.2 mm out of reach, so this times the nearest-admissible solve",
        "ik_reachable_us": "the same circle at z=0.12 m, reachable: solved to 1e-8 m",
        "baseline": "softcli.baseline: solve_ivp (RK45, rtol 1e-8) + scipy.optimize.root; IK with least_squares",
        "law_adaptive_step_us": "ComplianceController.step holding the reachable circle's first point, "
                                "K_d = diag(5, 5, 0) N/m, the tip wandering 1 mm, known load zero; seed and "
                                "observer the same (ratio_adaptive_observer_step: the adaptive law's target <= 1.3)",
        "fk_cli_imports": "one start of `softcli fk 0.5 0 0` under python -X importtime: seconds of its "
                          "top-level imports; numba_s: numba's import and its compiler context's registries",
    }
    return out


def format_table(res: dict) -> str:
    rows = [
        ("forward, warm-started", res["fk_us"], "us", "<= 20"),
        ("  of which inside the kernel", res.get("fk_kernel_us"), "us", ""),
        ("  of which Python around it", res.get("fk_python_us"), "us", "<= 5"),
        ("forward, the same point again", res.get("fk_same_us"), "us", ""),
        ("forward, cold (zero guess)", res["fk_cold_us"], "us", "<= 300"),
        ("forward + exact compliance", res["compliance_us"], "us", "<= 40"),
        ("IK, spec circle z=0.11 (unreachable)", res["ik_us"], "us", "<= 60"),
        ("IK, circle z=0.12 (reachable)", res["ik_reachable_us"], "us", "<= 50"),
        ("compliance-control step", res["control_step_us"], "us", "<= 80"),
        ("  ComplianceController.step, seed law", res.get("law_seed_step_us"), "us", ""),
        ("  ComplianceController.step, observer law", res.get("law_observer_step_us"), "us", ""),
        ("  ComplianceController.step, adaptive law", res.get("law_adaptive_step_us"), "us", ""),
        ("  adaptive / observer step", res.get("ratio_adaptive_observer_step"), "x", "<= 1.3"),
        ("batch forward, grid sweep", res["batch_fk_per_s"], "/s", ">= 100000"),
        ("batch forward, random sets", res["batch_fk_random_per_s"], "/s", ">= 100000"),
        ("baseline forward (scipy), warm", res["baseline_fk_us"], "us", ""),
        ("baseline forward (scipy), cold", res["baseline_fk_cold_us"], "us", ""),
        ("baseline IK (scipy)", res["baseline_ik_us"], "us", ""),
        ("multi-segment: forward, 1 segment", res.get("ms_fk_1_us"), "us", ""),
        ("  forward, 2 segments", res.get("ms_fk_2_us"), "us", ""),
        ("  forward, 3 segments", res.get("ms_fk_3_us"), "us", ""),
        ("  2 segments / (2 x single-segment)", res.get("ratio_ms_fk_2"), "x", "<= 1.2"),
        ("  3 segments / (3 x single-segment)", res.get("ratio_ms_fk_3"), "x", "<= 1.2"),
        ("  IK, 2 segments, least pressure", res.get("ms_ik_2_us"), "us", "<= 100"),
        ("  IK, 2 segments, least change", res.get("ms_ik_2_change_us"), "us", ""),
        ("  IK, 3 segments, least pressure", res.get("ms_ik_3_us"), "us", ""),
        ("  IK, 2 segments, cold (warm=False)", res.get("ms_ik_2_cold_us"), "us", ""),
        ("  IK, 2 segments, scipy (BVLS+SLSQP)", res.get("ms_ik_2_scipy_us"), "us", ""),
        ("  IK, single segment, same path", res.get("ms_single_ik_us"), "us", ""),
        ("interaction protocol (25 s sim, 1 kHz loop)", res["interaction_25s_wall_s"], "s", "< 15"),
        ("Aurora client vs emulator, pose rate", res["aurora_pose_hz"], "Hz", ">= 40"),
        ("softcli --help", res["help_s"], "s", "< 1"),
        ("softcli fk 0.5 0 0 (cached)", res["fk_cli_s"], "s", "<= 1"),
    ]
    lines = [f"softcli bench: medians of {res['runs']} runs, {res['steps']} RK4 steps, on {res['machine']}", ""]
    lines.append(f"{'what':40s} {'median':>12s}  {'target':>9s}")
    for name, v, unit, tgt in rows:
        val = "n/a" if v is None else (f"{v:,.0f} {unit}" if unit == "/s" else f"{v:,.1f} {unit}" if unit in ("us", "Hz") else f"{v:.2f} {unit}")
        lines.append(f"{name:40s} {val:>12s}  {tgt:>9s}")
    imp = res.get("fk_cli_imports")
    if imp and imp.get("total_s"):
        lines.append(f"{'  its imports (python -X importtime)':40s} {imp['total_s']:>10.2f} s")
        lines.append(f"{'    of which numba (import and context)':40s} {imp['numba_s']:>10.2f} s")
        lines.append("    largest: " + ", ".join(f"{k} {v:.2f} s" for k, v in imp["top"][:5]))
    if res.get("ratio_fk_baseline"):
        lines.append("")
        lines.append(f"speed-up over plain scipy: forward x{res['ratio_fk_baseline']:,.0f}, "
                     f"IK x{res['ratio_ik_baseline']:,.0f}" if res.get("ratio_ik_baseline") else "")
    return "\n".join(lines)
