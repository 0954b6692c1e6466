"""Time of reading and validating problem files (graspopt.problem_file), and of the structural scan alone.

For every catalog file: the best of ``--repeat`` runs of ``load_problem_file`` (TOML parse, scan, validation and
consistency checks), of ``problem_file_from_dict`` on the parsed dict, of the scan (nesting, dates, ranges) on its
own, and of ``plan_study`` for files with a ``[study]`` table (every study value validated). Also the time to
refuse a 1,000-level nested array and a ``linspace`` of 10^9 values (both refused up front).

Run: python benchmarks/bench_problem_files.py [--repeat 20]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tomllib
from pathlib import Path

from graspopt.problem_file import ProblemFileError, _scan, load_problem_file, problem_file_from_dict
from graspopt.study import plan_study

CATALOG = sorted((Path(__file__).resolve().parents[1] / "problems").glob("*.toml"))


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def refused(fn) -> None:
    try:
        fn()
    except ProblemFileError:
        return
    raise AssertionError("expected a ProblemFileError")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    print(f"{'file':28s} {'load (ms)':>10s} {'from dict':>10s} {'scan':>8s} {'plan study':>11s}")
    for path in CATALOG:
        raw = tomllib.loads(path.read_text())
        load = best(lambda p=path: load_problem_file(p), args.repeat)
        from_dict = best(lambda p=path, r=raw: problem_file_from_dict(r, source=str(p)), args.repeat)
        scan = best(lambda r=raw: _scan(r), args.repeat)
        plan = "-"
        if "study" in raw:
            t = best(lambda p=path, r=raw: plan_study(r, source=str(p)), max(1, args.repeat // 4))
            plan = f"{1e3 * t:11.2f}"
        print(f"{path.name:28s} {1e3 * load:10.2f} {1e3 * from_dict:10.2f} {1e3 * scan:8.3f} {plan:>11s}")
    with tempfile.TemporaryDirectory() as tmp:
        deep = Path(tmp) / "deep.toml"
        deep.write_text("x = " + "[" * 1000 + "]" * 1000 + "\n" + CATALOG[0].read_text())
        t = best(lambda: refused(lambda: load_problem_file(deep)), 3)
        print(f"refuse a 1000-level nested array: {1e3 * t:.2f} ms")
    flagship = tomllib.loads((CATALOG[0].parent / "flagship.toml").read_text())
    huge = {"parameters": [{"path": "load.moment", "linspace": [0.0, 1.0, 10**9]}]}
    t = best(lambda: refused(lambda: plan_study(flagship, study=huge)), 3)
    print(f"refuse a linspace of 10^9 values: {1e3 * t:.2f} ms")


if __name__ == "__main__":
    main()
