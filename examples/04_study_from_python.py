"""Run a parameter study from Python and read its rows.

The study is planned from the flagship problem file plus a `[study]` table given as a dict (the same keys as in
a problem file, see docs/batch.md): the object's weight varied over a few values, every case optimized as given
and with every finger sliding. Results go to a resumable SQLite store; re-running skips the finished cases.

    python examples/04_study_from_python.py [--out DIR] [--multistart N] [--workers N]
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import graspopt

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/example-study", help="the study's folder")
    parser.add_argument("--multistart", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)

    with open(ROOT / "problems" / "flagship.toml", "rb") as handle:
        raw = tomllib.load(handle)
    study = {
        "name": "example-weights",
        "modes": ["as_given", "sliding"],
        "multistart": args.multistart,
        "parameters": [{"path": "load.force[1]", "label": "weight_force_y", "values": [-0.5, -1.962, -4.0]}],
    }  # rows carry the varied values by key path; the label names the CSV column (graspopt export)
    plan = graspopt.plan_study(raw, study=study, source=str(ROOT / "problems" / "flagship.toml"))
    summary = graspopt.run_study(plan, out=args.out, workers=args.workers, quiet=True)
    print(f"{len(plan.cases)} cases planned, {summary.stored} stored now, {summary.failed} failed")

    store = graspopt.ResultStore(Path(args.out) / "study.sqlite", readonly=True)
    try:
        rows = store.rows()
    finally:
        store.close()
    print(f"{'F_y (N)':>8} {'mode':>9} {'status':>10} {'lambda_min (N/m)':>17} {'starts at best':>15}")
    for row in rows:
        print(f"{row['params']['load.force[1]']:8.3f} {row['mode']:>9} {row['status']:>10} "
              f"{row['min_eigenvalue']:17.4f} {row['n_reached_best']:>8}/{row['n_starts']}")
    return 0 if rows and all(row["success"] for row in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
