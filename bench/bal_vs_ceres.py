#!/usr/bin/env python3
"""Bundle adjustment (BAL): rigcal vs Ceres SPARSE_SCHUR / DENSE_SCHUR, side by side in one run.

For every BAL file (default: ../shared/data/bal/problem-49-7776-pre.txt), ``--reps`` rounds, each
round running, one process at a time and alternating so that machine noise hits both alike:

1. Ceres 2.1 (Debian libceres-dev), the peer program ../shared/bench/ceres_bal.cc built by
   ../shared/bench/build_ceres.sh (``-O3 -march=native``): Snavely reprojection residual
   (autodiff), LM, points eliminated first, gauge free, 1 thread, ``--linear sparse_schur``
   and ``--linear dense_schur``; its ``solver_total_time_s_median`` (ceres::Solve only);
2. rigcal: ``rigcal solve FILE --json --threads T`` for T = 1 and 2 (LM, Schur complement of the
   points, dense reduced camera system; initial damping 1e-4 = Ceres's initial trust region
   1e4); its ``summary.total_seconds`` (setup + iterations, no parsing).

Reported: final chi2 (= 2 cost, px^2), iterations, median time, and time ratios rigcal / Ceres
(below 1 = rigcal faster). The Markdown section is written between
``<!-- bal-vs-ceres:begin -->`` / ``<!-- bal-vs-ceres:end -->`` in BENCHMARKS.md
(``--dry-run`` prints it instead).

Usage (repository root; needs ``apt-get install -y libceres-dev`` and ``cargo build --release``):

    python3 bench/bal_vs_ceres.py --reps 5
"""
from __future__ import annotations

import argparse
import datetime
import json
import platform
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- bal-vs-ceres:begin -->", "<!-- bal-vs-ceres:end -->"


def run_json(cmd: list[str]) -> dict:
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr.strip()[-400:]}")
    lines = [l for l in p.stdout.splitlines() if l.strip().startswith("{")]
    return json.loads(lines[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", default=[str(REPO / "../shared/data/bal/problem-49-7776-pre.txt")])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--rigcal", default=str(REPO / "target/release/rigcal"))
    ap.add_argument("--ceres-build", default="/tmp/rigcal-ceres-bench")
    ap.add_argument("--dry-run", action="store_true")
    args = ap.parse_args()
    if not (Path(args.ceres_build) / "ceres_bal").exists():
        subprocess.run(["sh", str(REPO / "../shared/bench/build_ceres.sh")], check=True,
                       env={"BUILD": args.ceres_build, "PATH": "/usr/bin:/bin"})
    ceres = str(Path(args.ceres_build) / "ceres_bal")
    rows = []
    for f in args.files:
        res: dict[str, list[dict]] = {"ceres sparse_schur": [], "ceres dense_schur": [], "rigcal 1 thread": [],
                                       "rigcal 2 threads": []}
        for _ in range(args.reps):
            for lin in ("sparse_schur", "dense_schur"):
                d = run_json([ceres, f, "--linear", lin, "--reps", "1"])
                res[f"ceres {lin}"].append({"chi2": d["final_chi2"], "it": d["iterations"],
                                            "t": d["solver_total_time_s_median"]})
            for t, name in ((1, "rigcal 1 thread"), (2, "rigcal 2 threads")):
                d = run_json([args.rigcal, "solve", f, "--json", "--threads", str(t)])
                res[name].append({"chi2": 2 * d["final_cost"], "it": d["iterations"],
                                  "t": d["summary"]["total_seconds"], "lin": d["summary"]["linear_solver"],
                                  "conv": d["converged"]})
        med = {k: statistics.median(r["t"] for r in v) for k, v in res.items()}
        rows.append((Path(f).name, res, med))
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True).stdout.strip()
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    out = [BEGIN, "## Bundle adjustment (BAL): rigcal vs Ceres 2.1", "",
           f"Command: `python3 bench/bal_vs_ceres.py --reps {args.reps}` (rigcal {rev}, {now}, {cpu}, "
           f"{platform.system()}). Median of {args.reps} alternating rounds; times are the solve only "
           "(Ceres `Solve`, rigcal setup + iterations), no parsing. Ceres runs single-threaded (`num_threads = 1` in "
           "the peer program); the ratio column gives rigcal's time with 1 thread and with 2 threads over Ceres's "
           "1-thread time (below 1 = rigcal faster). Both start from the file's values with the gauge free.", ""]
    for name, res, med in rows:
        out += [f"### {name}", "", "| solver | final chi2 (px²) | iterations | median time | rigcal / this |",
                "|---|---|---|---|---|"]
        for k, v in res.items():
            chi2 = statistics.median(r["chi2"] for r in v)
            it = statistics.median(r["it"] for r in v)
            ratio = "" if k.startswith("rigcal") else \
                f"{med['rigcal 1 thread'] / med[k]:.2f} (1 thread), {med['rigcal 2 threads'] / med[k]:.2f} (2 threads)"
            extra = f" ({v[0]['lin']})" if "lin" in v[0] else ""
            out.append(f"| {k}{extra} | {chi2:.6e} | {it:g} | {med[k]:.3f} s | {ratio} |")
        c_r = statistics.median(r["chi2"] for r in res["rigcal 1 thread"])
        c_c = statistics.median(r["chi2"] for r in res["ceres sparse_schur"])
        out += ["", f"Final cost rigcal vs Ceres SPARSE_SCHUR: relative difference {(c_r - c_c) / c_c:+.2e}.", ""]
    out.append(END)
    section = "\n".join(out)
    if args.dry_run:
        print(section)
        return 0
    path = REPO / "BENCHMARKS.md"
    text = path.read_text()
    if BEGIN in text:
        text = text[: text.index(BEGIN)] + section + text[text.index(END) + len(END):]
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    path.write_text(text)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
