"""Wall time of each step of the command-line workflow on every catalog problem.

solve (``--multistart``, no figures) -> analyze result.json (sensitivities, error budget of 1000 samples, no
figures) -> certify result.json (SDP) -> compare design.toml (no figures) -> plot result.json, analysis.json and
compare.json (PNG), each step run in this process through ``graspopt.cli.main`` into a temporary folder, so the
import of the libraries is paid once, before the clock. Prints one row per problem (s) and the totals.

Usage: ``python benchmarks/bench_workflow.py [--multistart 2]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

from graspopt import cli

ROOT = Path(__file__).resolve().parents[1]

STEPS = ("solve", "analyze", "certify", "compare", "plot")


def run(*args) -> float:
    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        cli.main([str(a) for a in args])
    return time.perf_counter() - start


def workflow(source: Path, out: Path, multistart: int) -> dict[str, float]:
    times = {"solve": run("solve", source, "--out", out, "--multistart", multistart, "--no-plot", "-q"),
             "analyze": run("analyze", out / "result.json", "--no-plot", "-q"),
             "certify": run("certify", out / "result.json", "-q"),
             "compare": run("compare", out / "design.toml", "--out", out / "cmp", "--no-plot", "-q")}
    times["plot"] = sum(run("plot", out / name, "--out", out / "figs", "-q")
                        for name in ("result.json", "analysis.json", "cmp/compare.json"))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--multistart", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        workflow(ROOT / "problems" / "block.toml", Path(tmp) / "warm-up", 1)  # imports, first figure
        print(f"{'problem':<24}" + "".join(f"{s:>9}" for s in STEPS) + f"{'total':>9}   (s)")
        totals = dict.fromkeys(STEPS, 0.0)
        for source in sorted((ROOT / "problems").glob("*.toml")):
            times = workflow(source, Path(tmp) / source.stem, args.multistart)
            for step in STEPS:
                totals[step] += times[step]
            print(f"{source.stem:<24}" + "".join(f"{times[s]:9.2f}" for s in STEPS) + f"{sum(times.values()):9.2f}")
        print(f"{'all':<24}" + "".join(f"{totals[s]:9.2f}" for s in STEPS) + f"{sum(totals.values()):9.2f}")


if __name__ == "__main__":
    main()
