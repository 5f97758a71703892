#!/usr/bin/env python3
"""Pose-graph Levenberg-Marquardt: rigcal vs GTSAM, side by side in one run.

For every dataset (default: three 3D and three 2D g2o files from ../shared/data), in this order:

1. GTSAM LM in its own subprocess, via the peer script ../shared/bench/gtsam_posegraph.py
   (readG2o, PriorFactorPose2/3 on the first key at its initial value with variances 1e-6,
   default LevenbergMarquardtParams; only optimize() is timed, `--reps` times in that process);
2. rigcal with ``--threads 1`` and ``--threads 2``, ``--reps`` times each, every run its own
   subprocess: ``<rigcal> solve FILE --solver lm --threads T --json``.

Times are medians: GTSAM's optimize() time vs rigcal's ``solve_seconds`` (solve only, no parsing).
chi2 = 2 * cost, where cost = 0.5 * sum ||whitened residual||^2 (= GTSAM graph.error).
Peak memory = ru_maxrss reported by os.wait4 for each subprocess (KiB on Linux), max over reps.

The result is one Markdown section, written between the markers
``<!-- posegraph-vs-gtsam:begin -->`` / ``<!-- posegraph-vs-gtsam:end -->`` of BENCHMARKS.md at the
repository root (or ``--out PATH``); ``--dry-run`` prints it instead. A missing rigcal binary or a
failing run is reported in the table cell ("failed: ...") instead of aborting.

Usage (from the repository root, after ``pip install gtsam==4.3.0`` and ``cargo build --release``):

    python3 bench/posegraph_vs_gtsam.py                    # default datasets, 3 reps, writes BENCHMARKS.md
    python3 bench/posegraph_vs_gtsam.py --dry-run --reps 1 ../shared/data/posegraph/sphere2500.g2o

Only the Python standard library is used here; gtsam is needed by the peer script's interpreter.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent

BEGIN_MARKER = "<!-- posegraph-vs-gtsam:begin -->"
END_MARKER = "<!-- posegraph-vs-gtsam:end -->"
# rigcal's start: "none" = the file's values, the same start as GTSAM (default); "auto" =
# rigcal's default (chordal initialization of 3D graphs when it lowers the cost). Each mode has
# its own section in BENCHMARKS.md (markers suffixed with "-init-auto" for "auto").
RIGCAL_INIT = "none"

BENCHMARKS_HEADER = """# rigcal benchmarks

Every figure in this file is produced by the command shown in its section, run from the
repository root on the machine described there; re-run that command to regenerate the section
(the scripts live in `bench/`, see `bench/README.md`). Absolute times drift between runs and
machines; ratios taken from one run are the meaningful comparison.
"""

# Paths relative to the repository root.
DEFAULT_DATASETS = [
    "../shared/data/posegraph/sphere2500.g2o",
    "../shared/data/posegraph/parking-garage.g2o",
    "../shared/data/posegraph/torus3D.g2o",
    "../shared/data/posegraph2d/input_M3500_g2o.g2o",
    "../shared/data/posegraph2d/intel.g2o",
    "../shared/data/posegraph2d/city10000.g2o",
]
DEFAULT_GTSAM_SCRIPT = "../shared/bench/gtsam_posegraph.py"
DEFAULT_RIGCAL = "target/release/rigcal"
THREAD_COUNTS = (1, 2)
RIGCAL_FIELDS = ("initial_cost", "final_cost", "iterations", "converged", "solve_seconds",
                 "variables", "factors", "termination")
MAX_MSG_LEN = 120


# --------------------------------------------------------------------------------------------
# Running a subprocess and measuring its peak RSS
# --------------------------------------------------------------------------------------------

@dataclass
class ProcResult:
    """Outcome of one measured subprocess."""
    returncode: int | None
    stdout: str
    stderr: str
    max_rss_kib: int | None
    timed_out: bool = False
    launch_error: str | None = None

    def failure(self) -> str | None:
        """A one-line failure description, or None if the process exited with status 0."""
        if self.launch_error:
            return self.launch_error
        if self.timed_out:
            return "timed out"
        if self.returncode != 0:
            status = (f"killed by signal {-self.returncode}" if self.returncode < 0
                      else f"exit {self.returncode}")
            line = error_line(self.stderr) or error_line(self.stdout)
            return f"{status}: {line}" if line else status
        return None


def error_line(text: str) -> str:
    """The informative line of an error output: the first non-empty line, or, for a Python
    traceback, its last line (the exception)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if not lines:
        return ""
    return lines[-1] if lines[0].startswith("Traceback") else lines[0]


def run_measured(cmd: list[str], timeout: float) -> ProcResult:
    """Runs cmd to completion, reaping it with os.wait4 to get its ru_maxrss (KiB on Linux;
    includes descendants the child has waited for). Kills the child after `timeout` seconds."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        try:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=err)
        except OSError as e:
            return ProcResult(None, "", "", None, launch_error=f"cannot run {cmd[0]}: {e.strerror}")
        timed_out = threading.Event()

        def kill() -> None:
            timed_out.set()
            try:
                proc.kill()
            except ProcessLookupError:
                pass

        timer = threading.Timer(timeout, kill)
        timer.start()
        try:
            _, status, rusage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)  # reaped: keep Popen from waiting again
        out.seek(0)
        err.seek(0)
        return ProcResult(proc.returncode,
                          out.read().decode(errors="replace"),
                          err.read().decode(errors="replace"),
                          rusage.ru_maxrss,
                          timed_out=timed_out.is_set())


def kib_to_mib(kib: float) -> float:
    return kib / 1024.0


# --------------------------------------------------------------------------------------------
# GTSAM (peer script) and rigcal runs
# --------------------------------------------------------------------------------------------

@dataclass
class GtsamResult:
    error: str | None = None
    poses: int | None = None
    edges: int | None = None
    initial_chi2: float | None = None
    final_chi2: float | None = None
    iterations: int | None = None
    time_s: float | None = None
    times_s: list[float] = field(default_factory=list)
    max_rss_kib: int | None = None


def run_gtsam(python: str, script: Path, dataset: Path, reps: int, timeout: float) -> GtsamResult:
    """GTSAM LM on one dataset in one subprocess of the peer script (`reps` optimize() calls)."""
    fd, json_path = tempfile.mkstemp(prefix="gtsam_posegraph.", suffix=".json")
    os.close(fd)
    try:
        # --budget: the peer script stops repeating after 30 s by default; honour --reps instead.
        cmd = [python, str(script), str(dataset), "--methods", "LM", "--reps", str(reps),
               "--budget", "1e9", "--out", json_path]
        pr = run_measured(cmd, timeout)
        res = GtsamResult(max_rss_kib=pr.max_rss_kib)
        if pr.failure():
            res.error = pr.failure()
            return res
        try:
            with open(json_path) as f:
                rows = json.load(f)["results"]
            row = next(r for r in rows if r.get("method") == "LM")
        except (OSError, ValueError, KeyError, StopIteration) as e:
            res.error = f"no LM result in the peer script's JSON ({e.__class__.__name__})"
            return res
        if "failed" in row:
            res.error = str(row["failed"])
            return res
        res.poses = row["poses"]
        res.edges = row["edges"]
        res.initial_chi2 = row["initial_chi2"]
        res.final_chi2 = row["final_chi2"]
        res.iterations = row["iterations"]
        res.time_s = row["time_s_median"]
        res.times_s = row["times_s"]
        return res
    finally:
        os.unlink(json_path)


@dataclass
class RigcalRun:
    """One rigcal subprocess: its parsed JSON output or an error."""
    error: str | None = None
    out: dict | None = None
    max_rss_kib: int | None = None


def parse_rigcal_json(stdout: str) -> dict:
    """The JSON object rigcal prints; tolerates stray lines before it (uses the last line then)."""
    text = stdout.strip()
    if not text:
        raise ValueError("empty stdout")
    try:
        obj = json.loads(text)
    except ValueError:
        try:
            obj = json.loads(text.splitlines()[-1])
        except ValueError:
            raise ValueError(f"stdout is not a JSON object: {text.splitlines()[0]!r}") from None
    if not isinstance(obj, dict):
        raise ValueError("stdout is not a JSON object")
    missing = [k for k in RIGCAL_FIELDS if k not in obj]
    if missing:
        raise ValueError("JSON lacks " + ", ".join(missing))
    return obj


def run_rigcal(binary: Path, dataset: Path, threads: int, timeout: float) -> RigcalRun:
    cmd = [str(binary), "solve", str(dataset), "--solver", "lm", "--threads", str(threads), "--init", RIGCAL_INIT,
           "--json"]
    pr = run_measured(cmd, timeout)
    if pr.failure():
        return RigcalRun(error=pr.failure(), max_rss_kib=pr.max_rss_kib)
    try:
        return RigcalRun(out=parse_rigcal_json(pr.stdout), max_rss_kib=pr.max_rss_kib)
    except ValueError as e:
        return RigcalRun(error=f"bad output: {e}", max_rss_kib=pr.max_rss_kib)


@dataclass
class RigcalSummary:
    """Aggregate of the `reps` runs of one thread count."""
    error: str | None = None
    time_s: float | None = None
    times_s: list[float] = field(default_factory=list)
    initial_chi2: float | None = None
    final_chi2: float | None = None
    iterations: int | None = None
    converged: bool | None = None
    termination: str | None = None
    variables: int | None = None
    factors: int | None = None
    max_rss_kib: int | None = None
    chi2_spread: float = 0.0  # max relative deviation of final chi2 between reps


def summarize_rigcal(runs: list[RigcalRun]) -> RigcalSummary:
    failed = [r for r in runs if r.error]
    if failed:
        n = f" ({len(failed)}/{len(runs)} runs)" if len(runs) > 1 else ""
        return RigcalSummary(error=failed[0].error + n)
    outs = [r.out for r in runs]
    first = outs[0]
    chi2s = [2.0 * float(o["final_cost"]) for o in outs]
    spread = max(abs(rel_diff(c, chi2s[0]) or 0.0) for c in chi2s)
    return RigcalSummary(
        time_s=statistics.median(float(o["solve_seconds"]) for o in outs),
        times_s=[float(o["solve_seconds"]) for o in outs],
        initial_chi2=2.0 * float(first["initial_cost"]),
        final_chi2=chi2s[0],
        iterations=int(first["iterations"]),
        converged=bool(first["converged"]),
        termination=str(first["termination"]),
        variables=first["variables"],
        factors=first["factors"],
        max_rss_kib=max(r.max_rss_kib for r in runs if r.max_rss_kib is not None),
        chi2_spread=spread,
    )


@dataclass
class DatasetResult:
    path: Path
    gtsam: GtsamResult
    rigcal: dict[int, RigcalSummary]


def bench_dataset(dataset: Path, args: argparse.Namespace) -> DatasetResult:
    name = dataset.name
    if not dataset.is_file():
        msg = f"dataset not found: {dataset}"
        log(f"{name}: {msg}")
        return DatasetResult(dataset, GtsamResult(error=msg),
                             {t: RigcalSummary(error=msg) for t in THREAD_COUNTS})

    log(f"{name}: GTSAM LM x{args.reps} ...")
    g = run_gtsam(args.python, args.gtsam_script, dataset, args.reps, args.timeout)
    log(f"{name}: GTSAM " + (f"failed: {g.error}" if g.error else
                             f"t={g.time_s:.4f}s (runs: {', '.join(f'{t:.4f}' for t in g.times_s)}) "
                             f"chi2={g.final_chi2:.6e} it={g.iterations} "
                             f"rss={kib_to_mib(g.max_rss_kib):.1f}MiB"))

    runs: dict[int, list[RigcalRun]] = {t: [] for t in THREAD_COUNTS}
    if not args.rigcal_ok:
        for t in THREAD_COUNTS:
            runs[t].append(RigcalRun(error=args.rigcal_missing))
    else:
        # Alternate thread counts per repetition so slow drift of the machine affects both alike.
        for rep in range(args.reps):
            for t in THREAD_COUNTS:
                log(f"{name}: rigcal --threads {t} run {rep + 1}/{args.reps} ...")
                runs[t].append(run_rigcal(args.rigcal, dataset, t, args.timeout))
    summaries = {t: summarize_rigcal(runs[t]) for t in THREAD_COUNTS}
    for t, s in summaries.items():
        log(f"{name}: rigcal {t}t " + (f"failed: {s.error}" if s.error else
                                       f"t={s.time_s:.4f}s (runs: {', '.join(f'{t:.4f}' for t in s.times_s)}) "
                                       f"chi2={s.final_chi2:.6e} it={s.iterations} "
                                       f"rss={kib_to_mib(s.max_rss_kib):.1f}MiB"))
    return DatasetResult(dataset, g, summaries)


def python_baselines(python: str, timeout: float) -> dict[str, float | str]:
    """Peak RSS [MiB] of a bare interpreter and of an interpreter that only imports gtsam."""
    out: dict[str, float | str] = {}
    for label, code in (("python", "pass"), ("python+gtsam", "import gtsam")):
        pr = run_measured([python, "-c", code], timeout)
        out[label] = (f"failed: {pr.failure()}" if pr.failure()
                      else kib_to_mib(pr.max_rss_kib))
    return out


def gtsam_versions(python: str, timeout: float) -> tuple[str, str]:
    """(gtsam version, Python version) of the interpreter that runs GTSAM."""
    pr = run_measured([python, "-c", "import importlib.metadata as m, platform; "
                       "print(m.version('gtsam'), platform.python_version())"], timeout)
    if pr.failure() or len(pr.stdout.split()) != 2:
        return f"unknown ({pr.failure() or pr.stdout.strip()})", "unknown"
    gtsam, py = pr.stdout.split()
    return gtsam, py


# --------------------------------------------------------------------------------------------
# Machine description
# --------------------------------------------------------------------------------------------

def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def nproc() -> str:
    try:
        return subprocess.run(["nproc"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return str(len(os.sched_getaffinity(0)))


def git_revision() -> str:
    """Commit of the working tree (with '+dirty' if modified), or a note if there is none."""
    try:
        rev = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO_ROOT), "status", "--porcelain",
                                "--untracked-files=no"],
                               capture_output=True, text=True).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "no git commit"


# --------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------

def rel_diff(a: float | None, b: float | None) -> float | None:
    """(a - b) / |b|, or None when undefined."""
    if a is None or b is None or b == 0 or not (math.isfinite(a) and math.isfinite(b)):
        return None
    return (a - b) / abs(b)


def cell(text: object) -> str:
    """Text made safe for a Markdown table cell (one line, escaped pipes, bounded length)."""
    s = " ".join(str(text).split()).replace("|", "\\|")
    return s if len(s) <= MAX_MSG_LEN else s[:MAX_MSG_LEN - 3] + "..."


def failed(msg: str) -> str:
    return cell(f"failed: {msg}")


def fmt_time(t: float) -> str:
    return f"{t:.4f}" if t < 10 else f"{t:.2f}"


def fmt_chi2(c: float) -> str:
    return f"{c:.6e}"


def fmt_rss(kib: int | None) -> str:
    return "n/a" if kib is None else f"{kib_to_mib(kib):.1f}"


def ratio(r: RigcalSummary, g: GtsamResult) -> str:
    if r.error or g.error or not g.time_s:
        return "–"
    return f"{r.time_s / g.time_s:.3g}x"


def rigcal_iterations(s: RigcalSummary) -> str:
    if s.converged:
        return str(s.iterations)
    return cell(f"{s.iterations} (not converged: {s.termination})")


def table_row(d: DatasetResult) -> str:
    g, r1, r2 = d.gtsam, d.rigcal[1], d.rigcal[2]
    # Sizes from GTSAM (edges without its prior); from rigcal's own counts if GTSAM failed.
    poses, edges = g.poses, g.edges
    if poses is None and not r1.error:
        poses, edges = f"{r1.variables} (rigcal)", f"{r1.factors} factors (rigcal)"

    if g.error:
        gcells = [failed(g.error), "–", "–", fmt_rss(g.max_rss_kib)]
    else:
        gcells = [fmt_time(g.time_s), fmt_chi2(g.final_chi2), str(g.iterations),
                  fmt_rss(g.max_rss_kib)]

    # chi2 / iterations / RSS come from the 1-thread runs; a 2-thread value is added when different.
    ok = [s for s in (r1, r2) if not s.error]
    if not ok:
        chi2 = its = rss = "–"
        chi2_diff = "–"
    else:
        base = ok[0]
        chi2 = fmt_chi2(base.final_chi2)
        its = rigcal_iterations(base)
        if not r1.error and not r2.error:
            if abs(rel_diff(r2.final_chi2, r1.final_chi2) or 0.0) > 1e-9:
                chi2 += f" / {fmt_chi2(r2.final_chi2)} (2t)"
            if r2.iterations != r1.iterations:
                its += f" / {r2.iterations} (2t)"
        rss = " / ".join(fmt_rss(s.max_rss_kib) if not s.error else "–" for s in (r1, r2))
        rd = rel_diff(base.final_chi2, g.final_chi2) if not g.error else None
        chi2_diff = "–" if rd is None else f"{rd:+.2e}"

    def rig_time(s: RigcalSummary) -> str:
        return failed(s.error) if s.error else fmt_time(s.time_s)

    cells = [d.path.name, "–" if poses is None else str(poses), "–" if edges is None else str(edges),
             *gcells,
             rig_time(r1), ratio(r1, g), rig_time(r2), ratio(r2, g),
             chi2, its, rss, chi2_diff]
    return "| " + " | ".join(cells) + " |"


TABLE_HEADER = [
    "dataset", "poses", "edges",
    "GTSAM LM time [s]", "GTSAM chi2", "GTSAM iterations", "GTSAM peak RSS [MiB]",
    "rigcal 1-thread time [s]", "ratio rigcal/GTSAM (1 thread)",
    "rigcal 2-thread time [s]", "ratio rigcal/GTSAM (2 threads)",
    "rigcal chi2", "rigcal iterations", "rigcal peak RSS [MiB] (1t / 2t)", "chi2 rel. diff",
]


def consistency_notes(results: list[DatasetResult]) -> list[str]:
    """Checks that both programs solved the same problem: pose counts, initial chi2,
    repeatability of rigcal's final chi2."""
    notes = []
    init_ok, init_bad = [], []
    for d in results:
        g = d.gtsam
        for t, s in d.rigcal.items():
            if s.error:
                continue
            if s.chi2_spread > 1e-9:
                notes.append(f"{d.path.name}: rigcal {t}-thread final chi2 varies between runs "
                             f"by up to {s.chi2_spread:.1e} (relative).")
        s = next((s for s in d.rigcal.values() if not s.error), None)
        if s is None or g.error:
            continue
        if s.variables != g.poses:
            notes.append(f"{d.path.name}: rigcal reports {s.variables} variables, GTSAM {g.poses} poses.")
        if s.factors not in (g.edges, g.edges + 1):
            notes.append(f"{d.path.name}: rigcal reports {s.factors} factors, GTSAM {g.edges} edges "
                         "(+1 prior).")
        rd = rel_diff(s.initial_chi2, g.initial_chi2)
        if rd is not None and abs(rd) <= 1e-6:
            init_ok.append(d.path.name)
        else:
            init_bad.append(f"{d.path.name} (rigcal {fmt_chi2(s.initial_chi2)} vs GTSAM "
                            f"{fmt_chi2(g.initial_chi2)})")
    if init_ok:
        notes.append("Initial chi2 of rigcal and GTSAM agree within 1e-6 (same cost function) on: "
                     + ", ".join(init_ok) + ".")
    if init_bad:
        notes.append("Initial chi2 differs by more than 1e-6 relative (different residual or "
                     "information convention, compare final chi2 with care): " + "; ".join(init_bad) + ".")
    return notes


def render_section(results: list[DatasetResult], meta: dict) -> str:
    b = meta["baselines"]

    def mib(v: float | str) -> str:
        return f"{v:.1f} MiB" if isinstance(v, float) else str(v)

    lines = [
        "## Pose graphs: rigcal LM vs GTSAM LM"
        + (" (same start: the file's values)" if RIGCAL_INIT == "none"
           else " (rigcal's default start: chordal initialization of 3D graphs, its time included)"),
        "",
        f"Generated {meta['date']} by (from {meta['cwd']}):",
        "",
        "```",
        meta["command"],
        "```",
        "",
        f"* Machine: `nproc` = {meta['nproc']}, CPU: {meta['cpu']}, {meta['platform']}, "
        f"Python {meta['python_version']}.",
        f"* GTSAM {meta['gtsam_version']} (PyPI wheel) through `{meta['gtsam_script']}`; "
        f"rigcal `{meta['rigcal']}` (tree {meta['git']}).",
        f"* Time: median of {meta['reps']} run{'s' if meta['reps'] != 1 else ''}, solve only — GTSAM `optimize()` of "
        "`LevenbergMarquardtOptimizer` with default parameters (graph built and a prior on the first "
        "pose at its initial value, variances 1e-6; all reps in one process) vs rigcal's "
        f"`solve_seconds` (`solve FILE --solver lm --threads T --init {RIGCAL_INIT} --json`, every run its own process, "
        "parsing excluded). Runs are sequential, per dataset GTSAM first, then rigcal alternating "
        "1 and 2 threads. Ratio < 1 means rigcal is faster.",
        "* chi2 = 2 × cost, cost = 0.5·Σ‖whitened residual‖² (= GTSAM `graph.error`, which "
        "includes its ~0 gauge prior). chi2 rel. diff = (rigcal − GTSAM) / GTSAM on the final chi2 "
        "(1-thread run).",
        "* Peak RSS = `ru_maxrss` from `os.wait4` of each process, max over its runs. **The GTSAM figure "
        "includes the Python interpreter, numpy and the gtsam module:** a bare "
        f"`python3 -c 'import gtsam'` peaks at {mib(b['python+gtsam'])} "
        f"(`python3 -c pass`: {mib(b['python'])}), so GTSAM's own data is roughly the difference.",
        "* Absolute times on a shared VM drift by up to ~25 % between runs; treat ratios between "
        "~0.8 and ~1.3 as ties.",
        "",
        "| " + " | ".join(TABLE_HEADER) + " |",
        "|" + "|".join("---" for _ in TABLE_HEADER) + "|",
    ]
    lines += [table_row(d) for d in results]
    notes = consistency_notes(results)
    if notes:
        lines += ["", "Checks:", ""] + [f"* {n}" for n in notes]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# Writing BENCHMARKS.md
# --------------------------------------------------------------------------------------------

def splice_section(existing: str | None, section: str) -> str:
    """The new file content: `section` between the markers, everything else kept as is."""
    block = f"{BEGIN_MARKER}\n{section.rstrip()}\n{END_MARKER}"
    if existing is None:
        return f"{BENCHMARKS_HEADER}\n{block}\n"
    nb, ne = existing.count(BEGIN_MARKER), existing.count(END_MARKER)
    if nb == 0 and ne == 0:
        return existing.rstrip("\n") + "\n\n" + block + "\n"
    b, e = existing.find(BEGIN_MARKER), existing.find(END_MARKER)
    if nb != 1 or ne != 1 or e < b:
        raise ValueError(f"expected one '{BEGIN_MARKER}' followed by one '{END_MARKER}' "
                         f"(found {nb} and {ne}); fix the file by hand")
    return existing[:b] + block + existing[e + len(END_MARKER):]


def write_atomically(path: Path, text: str) -> None:
    """Writes text to path via a temporary file in the same directory and os.replace."""
    try:
        mode = path.stat().st_mode & 0o777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------

def log(msg: str) -> None:
    print(f"[posegraph_vs_gtsam] {msg}", file=sys.stderr, flush=True)


def repo_path(p: str) -> Path:
    """A path as given on the command line (relative to the cwd), or a default (relative to the
    repository root)."""
    return Path(p) if Path(p).is_absolute() else (REPO_ROOT / p)


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description="Pose-graph LM: rigcal (1 and 2 threads) vs GTSAM, written to BENCHMARKS.md.")
    ap.add_argument("datasets", nargs="*",
                    help="g2o files (default: sphere2500, parking-garage, torus3D, input_M3500_g2o, "
                         "intel, city10000 from ../shared/data)")
    ap.add_argument("--reps", type=int, default=3, help="repetitions per library and thread count (default: 3)")
    ap.add_argument("--rigcal", default=None,
                    help=f"rigcal binary (default: {DEFAULT_RIGCAL} in the repository root)")
    ap.add_argument("--gtsam-script", default=None,
                    help=f"peer GTSAM script (default: {DEFAULT_GTSAM_SCRIPT} from the repository root)")
    ap.add_argument("--python", default=sys.executable,
                    help="interpreter with gtsam installed, used for the GTSAM runs and the RSS "
                         "baseline (default: this interpreter)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per subprocess before it is killed (default: 1800)")
    ap.add_argument("--out", default=None,
                    help="Markdown file to update (default: BENCHMARKS.md in the repository root)")
    ap.add_argument("--init", choices=["none", "auto", "chordal"], default="none",
                    help="rigcal's start: none = the file's values as GTSAM (default); auto = rigcal's default")
    ap.add_argument("--dry-run", action="store_true", help="print the section, write nothing")
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error("--reps must be >= 1")
    args.datasets = ([Path(p).absolute() for p in args.datasets] if args.datasets
                     else [repo_path(p) for p in DEFAULT_DATASETS])
    args.rigcal = Path(args.rigcal).absolute() if args.rigcal else REPO_ROOT / DEFAULT_RIGCAL
    args.gtsam_script = (Path(args.gtsam_script).absolute() if args.gtsam_script
                         else repo_path(DEFAULT_GTSAM_SCRIPT))
    args.out = Path(args.out).absolute() if args.out else REPO_ROOT / "BENCHMARKS.md"
    global RIGCAL_INIT, BEGIN_MARKER, END_MARKER
    RIGCAL_INIT = args.init
    if args.init != "none":
        BEGIN_MARKER = f"<!-- posegraph-vs-gtsam-init-{args.init}:begin -->"
        END_MARKER = f"<!-- posegraph-vs-gtsam-init-{args.init}:end -->"
    return args


def display_path(p: Path) -> str:
    """p relative to the repository root if it is inside it or in a sibling directory
    (../shared/...), else absolute."""
    rel = os.path.relpath(p, REPO_ROOT)
    return str(p) if rel.startswith(os.pardir + os.sep + os.pardir) else rel


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    args.rigcal_ok = args.rigcal.is_file() and os.access(args.rigcal, os.X_OK)
    args.rigcal_missing = (f"rigcal binary not found: {display_path(args.rigcal)} "
                           "(run cargo build --release)")
    if not args.rigcal_ok:
        log(args.rigcal_missing)
    if not args.gtsam_script.is_file():
        log(f"GTSAM peer script not found: {args.gtsam_script}")

    started = datetime.datetime.now(datetime.timezone.utc)
    t0 = time.monotonic()
    baselines = python_baselines(args.python, args.timeout)
    log(f"RSS baselines: {baselines}")
    results = [bench_dataset(d, args) for d in args.datasets]
    log(f"done in {time.monotonic() - t0:.0f} s")

    cwd = Path.cwd().resolve()
    gtsam_version, python_version = gtsam_versions(args.python, args.timeout)
    meta = {
        "date": started.strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python3 " + shlex.join(sys.argv),
        "cwd": "the repository root" if cwd == REPO_ROOT else f"`{cwd}`",
        "nproc": nproc(),
        "cpu": cpu_model(),
        "platform": f"{platform.system()} {platform.release()} {platform.machine()}",
        "python_version": python_version,
        "gtsam_version": gtsam_version,
        "gtsam_script": display_path(args.gtsam_script),
        "rigcal": display_path(args.rigcal),
        "git": git_revision(),
        "reps": args.reps,
        "baselines": baselines,
    }
    section = render_section(results, meta)

    if args.dry_run:
        sys.stdout.write(section)
        return 0
    try:
        existing = args.out.read_text() if args.out.exists() else None
        new_text = splice_section(existing, section)
    except (OSError, ValueError) as e:
        log(f"cannot update {args.out}: {e}")
        sys.stdout.write(section)
        return 2
    write_atomically(args.out, new_text)
    log(f"wrote section to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
