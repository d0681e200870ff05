"""Fuzz: every input reader of calib on seeded mutations of valid files; counts of each outcome.

Mutates a valid seed file of every reader (camera in its YAML, FileStorage YAML and XML forms,
masks of every type, points in Tsai's text and CSV, robot poses, the slit setup, measurements,
path and pose JSON) by one to three seeded mutations: byte flips, truncation, huge and
non-finite numbers, deep nesting, YAML aliases and tags, bad encodings, long lines and fields,
lines removed or repeated, values of the wrong type (calib_synth/fuzz.py). --cases of them run the
reader in this process, --cli of them run "calib ..." as a fresh process. A case is "clean" (a
one-line calib error that names the file and shows no long piece of it; for the command line:
one "calib: error:" line, exit 3 or 4), "exit 0" (a valid result; strict JSON), "traceback"
(any other exception or output), "warning" (a Python warning), "hang" (over --hang-s seconds),
"changed" (the input changed) or "bad-json" (NaN or Infinity written). Every case but clean and
exit 0 is listed with its mutations. Exit code 1 when any case failed.

With --known, runs instead the known hostile files (a billion laughs, 1000-deep nesting, a bad
tag, non-UTF-8 bytes, CSV fields over 131,072 characters, huge integers, 2 MB and 10 MB lines,
1e308 and -1e308) as "calib ..." processes, each stopped at --known-timeout seconds, and prints
each one's exit code, time and first stderr line; --calib-path DIR measures the calib package
in DIR (another checkout) instead; so does it for the --cli cases (no in-process cases are
run then).
"""

from __future__ import annotations

import collections
import shutil
import tempfile
import time
from pathlib import Path

from calib_synth import fuzz
from calib_synth.studies._common import add_json, add_seed, add_study, emit_json, positive_int, print_table

NAME = "fuzz"
_COLUMNS = ("cases", "clean", "ok", "traceback", "warning", "hang", "changed", "bad-json")


def fuzz_study(n_cases: int, n_cli: int, seed: int, hang_s: float = fuzz.HANG_S,
               calib_path: str | None = None) -> dict:
    """Run ``n_cases`` in-process cases and ``n_cli`` command-line cases from ``seed``; the counts
    (per run and per reader), the failures, and the slowest case. With ``calib_path`` (another
    checkout's calib), the command-line cases only."""
    out = {"seed": seed, "hang_s": hang_s, "calib_path": calib_path, "runs": {}}
    runs = [("in-process", 0 if calib_path else n_cases, fuzz.run_case),
            ("cli", n_cli, lambda t, d, f: fuzz.run_cli_case(t, d, f, hang_s, calib_path))]
    for run, n, runner in runs:
        results, failures, by_target = [], [], collections.defaultdict(list)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="calib-fuzz-") as tmp:
            for i, target, data, names in fuzz.cases(n, seed + (0 if run == "in-process" else 1)):
                folder = Path(tmp) / str(i)
                folder.mkdir()
                r = runner(target, data, folder, hang_s) if run == "in-process" else runner(target, data, folder)
                results.append(r)
                by_target[target.name].append(r)
                if r["outcome"] not in ("clean", "ok"):
                    failures.append({"case": i, "target": target.name, "mutations": names, **r})
                shutil.rmtree(folder)
        out["runs"][run] = {"total": fuzz.summarise(results), "seconds": time.perf_counter() - t0,
                            "by_target": {k: fuzz.summarise(v) for k, v in by_target.items()},
                            "failures": failures}
    return out


def fuzz_table(data: dict) -> str:
    head = f"{'run / reader':26s}" + "".join(f"{c.replace('ok', 'exit 0'):>10s}" for c in _COLUMNS) + "  slowest s"
    lines = [f"seed {data['seed']}, hang bound {data['hang_s']:g} s", head]
    for run, r in data["runs"].items():
        if not r["total"]["cases"]:
            continue
        for name, counts in [*r["by_target"].items(), (f"{run} total", r["total"])]:
            lines.append(f"{name:26s}" + "".join(f"{counts[c]:10d}" for c in _COLUMNS)
                         + f"  {counts['slowest_s']:9.2f}")
        lines.append(f"{run}: {r['seconds']:.1f} s")
        for f in r["failures"]:
            lines.append(f"  FAILED case {f['case']} {f['target']} {'+'.join(f['mutations'])}: {f['outcome']}: "
                         f"{f['detail'][:160]}")
    return "\n".join(lines)


def known_study(timeout: float, calib_path: str | None) -> dict:
    """The known hostile cases (:func:`calib_synth.fuzz.known_cases`), each as a fresh process."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="calib-known-") as tmp:
        for name, args in fuzz.known_cases(Path(tmp)):
            rows.append({"case": name, "command": "calib " + " ".join(args).replace(str(fuzz.samples_dir()), "samples"),
                         **fuzz.run_known(args, Path(tmp), timeout, calib_path)})
    return {"calib_path": calib_path, "timeout_s": timeout, "known": rows}


def known_table(data: dict) -> str:
    lines = [f"{'case':36s} {'exit':>5s} {'s':>6s} {'lines':>5s}  first stderr line"]
    for r in data["known"]:
        first = ("(traceback) " if r["traceback"] else "") + r["first"][:110]
        bad_json = "  [--json not strict]" if r["strict_json"] is False else ""
        lines.append(f"{r['case']:36s} {r['exit']!s:>5s} {r['seconds']:6.2f} {r['lines']:5d}  {first}{bad_json}")
    return "\n".join(lines)


def add_parser(sub) -> None:
    st = add_study(sub, NAME, __doc__)
    st.add_argument("--cases", type=positive_int, default=2000, metavar="N",
                    help="cases run in this process (default 2000)")
    st.add_argument("--cli", type=int, default=40, metavar="N", help="cases run as 'calib ...' (default 40)")
    st.add_argument("--hang-s", type=float, default=fuzz.HANG_S, metavar="S",
                    help=f"a case over S seconds is a hang (default {fuzz.HANG_S:g})")
    st.add_argument("--known", action="store_true", help="run the known hostile files instead (see above)")
    st.add_argument("--known-timeout", type=float, default=30.0, metavar="S",
                    help="with --known: stop each case after S seconds (default 30)")
    st.add_argument("--calib-path", metavar="DIR",
                    help="measure the calib package in DIR (another checkout): the --known or --cli cases only")
    add_seed(st)
    add_json(st)


def run(args) -> int:
    if args.known:
        data = known_study(args.known_timeout, args.calib_path)
        print_table(known_table(data), args)
        emit_json(data, args.json)
        return 0
    data = fuzz_study(args.cases, max(args.cli, 0), args.seed, args.hang_s, args.calib_path)
    print_table(fuzz_table(data), args)
    emit_json(data, args.json)
    return 1 if any(r["failures"] for r in data["runs"].values()) else 0
