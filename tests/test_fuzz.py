"""Fuzzing of the problem-file reader and ``graspopt check`` with mutated catalog files (a seeded generator).

Every mutated file either loads (its [study] included, as ``check`` and ``batch`` validate it) or is refused with a
:class:`ProblemFileError` that names the file and, for each issue, a key path the key-path parser reads back (or,
for a file that is not TOML at all, a line). Anything else (another exception, an issue without a place) is a bug.
``graspopt check`` on the same files exits 0 or 2 and never prints a traceback or "internal error".

A fast run is part of the suite; the larger one is marked ``slow``. Run this file with ``-s`` to see the counts.
"""

from __future__ import annotations

import copy
import datetime
import random
import tomllib
from collections import Counter
from pathlib import Path

import pytest

from graspopt import cli
from graspopt.keypaths import KeyPathError, parse_path
from graspopt.problem_file import ProblemFileError, load_problem_file, problem_file_from_dict
from graspopt.study import plan_study

ROOT = Path(__file__).resolve().parents[1]
CATALOG = sorted((ROOT / "problems").glob("*.toml"))
TEXTS = {path.stem: path.read_text() for path in CATALOG}

#: TOML values that have broken readers before: non-finite, out of range, dates, wrong types, deep nesting.
NASTY_TOML = [
    "nan", "inf", "-inf", "1e400", "1" + "0" * 400, "-" + "9" * 30, "5e-324", "1e300", "-0.0", "0", "-1", "-1e-300",
    "2147483648", "9223372036854775808", "1979-05-27", "07:32:00", "1979-05-27T07:32:00Z", "1979-05-27 07:32:00",
    '"x"', '""', '"1.0"', '"a\\n"', '"' + "n" * 300 + '"', "true", "false", "[]", "[1]", "[1, 2, 3]",
    "[nan, 1]", "[1979-05-27, 1]", "[[1, 2]]", "{}", "{ init = 1 }", "{ min = 1, max = 0 }",
    "{ init = [1, 2], min = [0, 0], max = [3, 3] }", "{ min = -1e400, max = 1 }", "[" * 60 + "]" * 60,
    "[" * 1100 + "]" * 1100, "{ a = " * 1100 + "1" + " }" * 1100, '"rolling"', '"sliding"', '"ellipse"',
]

#: Python values for the dict API (problem_file_from_dict): also what TOML cannot write.
NASTY_PY = [
    None, (), (1.0, 2.0), [None], float("nan"), 10**400, -(10**400), 5e-324, 1e300, True, "", "0.5",
    datetime.date(1979, 5, 27), datetime.time(7, 32), datetime.datetime(1979, 5, 27, 7, 32), {}, {"init": None},
    {"min": "a", "max": "b"}, [[[[1.0]]]], object(), b"bytes", 1 + 2j, -1, 0, 2**31, 2**63,
]

KEY_TYPOS = ["fingerz", "stifness", "forse", "shap", "semi_axis", "loactaion", "min_normal_forc", "seedd", "combin",
             "pathh", "linspace2", "x" * 200]


def _mutate_text(rng: random.Random, text: str) -> str:
    lines = text.splitlines()
    kind = rng.randrange(9)
    assignments = [i for i, line in enumerate(lines) if "=" in line and not line.lstrip().startswith("#")]
    if kind <= 2 and assignments:  # a value replaced by a nasty one
        i = rng.choice(assignments)
        key = lines[i].split("=", 1)[0]
        lines[i] = f"{key}= {rng.choice(NASTY_TOML)}"
    elif kind == 3 and assignments:  # a key misspelled
        i = rng.choice(assignments)
        lines[i] = f"{rng.choice(KEY_TYPOS)} = {lines[i].split('=', 1)[1]}"
    elif kind == 4 and lines:  # a line deleted
        del lines[rng.randrange(len(lines))]
    elif kind == 5 and lines:  # a line duplicated (duplicate keys, tables)
        i = rng.randrange(len(lines))
        lines.insert(i, lines[i])
    elif kind == 6:  # a table header inserted
        lines.insert(rng.randrange(len(lines) + 1), rng.choice(["[object]", "[[fingers]]", "[study]", "[solver]",
                                                                 "[[study.parameters]]", "[load.force]", "[x.y.z]"]))
    elif kind == 7:  # truncated
        return text[:rng.randrange(len(text) + 1)]
    else:  # a character replaced (quotes, brackets, control characters)
        chars = list(text)
        if chars:
            chars[rng.randrange(len(chars))] = rng.choice(['"', "[", "]", "{", "=", "\n", "\x00", "\x7f", ".", "'"])
        return "".join(chars)
    return "\n".join(lines) + "\n"


def _paths(data, prefix=()):
    """Every (key path tokens) of a raw dict, containers included."""
    out = []
    if isinstance(data, dict):
        for key, value in data.items():
            out.append(prefix + (key,))
            out.extend(_paths(value, prefix + (key,)))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            out.append(prefix + (i,))
            out.extend(_paths(value, prefix + (i,)))
    return out


def _mutate_dict(rng: random.Random, data: dict) -> dict:
    data = copy.deepcopy(data)
    for _ in range(rng.randint(1, 3)):
        paths = _paths(data)
        if not paths:
            break
        path = rng.choice(paths)
        node = data
        for token in path[:-1]:
            node = node[token]
        value = rng.choice(NASTY_PY)
        if rng.random() < 0.15 and isinstance(node, dict):
            node.pop(path[-1], None)
        else:
            node[path[-1]] = copy.copy(value) if isinstance(value, (dict, list)) else value
    return data


def _is_clean(error: ProblemFileError, source: str | None) -> bool:
    if error.source != source or not error.errors:
        return False
    for issue in error.errors:
        if issue.key:
            try:
                parse_path(issue.key)
            except KeyPathError:
                if not issue.key.startswith(tuple(KEY_TYPOS)):  # a misspelled key is named as written
                    return False
        elif issue.line is None and not any(w in issue.message for w in ("TOML", "UTF-8", "nested too deeply")):
            return False
    return True


def _validate(loaded) -> None:
    """What ``check`` and ``batch`` validate beyond the problem: the [study] table."""
    if loaded.study is not None:
        plan_study(loaded.raw, source=loaded.source, default_name=loaded.problem.name)


#: The problems of the text-mutated files that loaded in the last :func:`fuzz` run.
accepted: list = []


def fuzz(n_text: int, n_dict: int, seed: int, tmp_path: Path, n_cli: int, capsys) -> Counter:
    """Run the fuzzer; returns counts of 'loaded', 'refused' (clean) and 'other' (with examples printed)."""
    rng = random.Random(seed)
    counts: Counter = Counter()
    others: list[str] = []
    stems = sorted(TEXTS)
    files = []
    accepted.clear()
    for n in range(n_text):
        stem = rng.choice(stems)
        path = tmp_path / f"{stem}-{n}.toml"
        mutated = _mutate_text(rng, TEXTS[stem])
        path.write_bytes(mutated.encode("utf-8", errors="surrogateescape")
                         if rng.random() < 0.95 else mutated.encode("utf-8")[:-1] + b"\xff")
        files.append(path)
        try:
            loaded = load_problem_file(path)
            _validate(loaded)
            counts["loaded"] += 1
            accepted.append(loaded.problem)
        except ProblemFileError as exc:
            counts["refused" if _is_clean(exc, str(path)) else "other"] += 1
            if not _is_clean(exc, str(path)):
                others.append(f"{path.name}: unclean refusal {exc}")
        except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
            counts["other"] += 1
            others.append(f"{path.name}: {type(exc).__name__}: {str(exc)[:200]}")
    raws = {stem: tomllib.loads(text) for stem, text in TEXTS.items()}
    for n in range(n_dict):
        stem = rng.choice(stems)
        data = _mutate_dict(rng, raws[stem])
        source = f"{stem}-dict-{n}"
        try:
            _validate(problem_file_from_dict(data, source=source))
            counts["loaded"] += 1
        except ProblemFileError as exc:
            counts["refused" if _is_clean(exc, source) else "other"] += 1
            if not _is_clean(exc, source):
                others.append(f"{source}: unclean refusal {exc}")
        except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
            counts["other"] += 1
            others.append(f"{source}: {type(exc).__name__}: {str(exc)[:200]}")
    for path in rng.sample(files, min(n_cli, len(files))):
        extra = []
        if rng.random() < 0.5:  # a --set override at a path of a catalog file, with a nasty value
            stem = rng.choice(stems)
            tokens = rng.choice(_paths(raws[stem]))
            key = "".join(f"[{t}]" if isinstance(t, int) else f".{t}" for t in tokens).lstrip(".")
            extra = ["--set", f"{key}={rng.choice(NASTY_TOML)}"]
        status = cli.main(["check", str(path), "--quiet", *extra])
        out, err = capsys.readouterr()
        counts[f"check exit {status}"] += 1
        if status not in (0, 2) or "Traceback" in out + err or "internal error" in err:
            counts["check other"] += 1
            others.append(f"check {path.name} {extra}: exit {status}: {err[:300]}")
    counts["tried"] = n_text + n_dict
    with capsys.disabled():
        print(f"\nfuzz seed {seed}: {dict(counts)}")
        for line in others[:20]:
            print("  " + line)
    return counts


def test_fuzz_fast(tmp_path, capsys):
    counts = fuzz(120, 120, seed=1, tmp_path=tmp_path, n_cli=25, capsys=capsys)
    assert counts["other"] == 0 and counts["check other"] == 0, counts
    assert counts["refused"] > 0 and counts["loaded"] > 0  # the mutations reach both outcomes


@pytest.mark.slow
def test_fuzz_large(tmp_path, capsys):
    counts = fuzz(700, 700, seed=2, tmp_path=tmp_path, n_cli=60, capsys=capsys)
    assert counts["other"] == 0 and counts["check other"] == 0, counts
    # what check accepts, solve takes: a short solve of some accepted files never refuses its input
    from dataclasses import replace

    from graspopt.model import GraspInputError
    from graspopt.optimize import solve

    for problem in accepted[:3]:
        short = problem.replace(solver=replace(problem.solver, multistart=1, max_iter=15))
        try:
            result = solve(short)
        except GraspInputError as exc:  # pragma: no cover - the failure this test looks for
            pytest.fail(f"{problem.source}: check accepted it, solve refused its input: {exc}")
        assert result.status is not None
