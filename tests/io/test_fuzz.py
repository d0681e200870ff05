"""The fuzz test: every input reader of calib on seeded mutations of a valid file (calib_synth/fuzz.py)
gives a clean one-line calib error or a valid result, within the hang bound, with no traceback,
no Python warning, the input unchanged, and strict JSON. A fixed seed and a small budget; the
study ``python -m calib_synth.study fuzz --cases N`` runs it long."""

from __future__ import annotations

import json
import random
import re

import pytest

from calib_synth import fuzz
from tests.badinput import EXIT_DEGENERATE, EXIT_INPUT, EXIT_OK, EXIT_PARTIAL, run_calib

TARGETS = fuzz.targets()
#: In-process cases per reader (CI budget) and the seed.
PER_TARGET, SEED = 12, 20211225


def test_every_reader_and_mask_type_is_a_target():
    kinds = {t.kind for t in TARGETS}
    assert kinds == {"camera", "mask", "points", "robot", "setup", "measurements", "measurements-yz", "path", "pose"}
    names = {t.name for t in TARGETS}
    assert {f"mask-{k}" for k in ("circles", "acircles", "chessboard", "charuco", "aruco", "apriltag")} <= names
    assert {"camera-tsai", "camera-opencv", "camera-filestorage", "camera-xml", "points-tsai", "points-csv"} <= names


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
def test_the_seed_is_valid(tmp_path, target):
    """Each unmutated seed is read as a valid result: the fuzzer starts from real files."""
    r = fuzz.run_case(target, target.seed.encode("utf-8"), tmp_path)
    assert r["outcome"] == "ok", r


def test_every_mutation_changes_its_input():
    rng = random.Random(SEED)
    seed = TARGETS[0].seed.encode()
    for name, mutation in fuzz.MUTATIONS.items():
        if name in ("truncate", "lines"):  # may, by chance, keep the file
            continue
        assert mutation(seed, rng) != seed, name


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
def test_mutated_inputs_fail_cleanly_in_process(tmp_path, target):
    rng = random.Random(f"{SEED}-{target.name}")
    failures, outcomes = [], []
    for i in range(PER_TARGET):
        data, names = fuzz.mutate(target.seed.encode("utf-8"), rng)
        folder = tmp_path / str(i)
        folder.mkdir()
        r = fuzz.run_case(target, data, folder)
        outcomes.append(r["outcome"])
        if r["outcome"] not in ("clean", "ok"):
            failures.append((i, names, r))
    assert not failures, failures
    assert "clean" in outcomes  # the mutations do reach the readers' errors


@pytest.mark.parametrize("kind", ["camera", "mask", "points", "robot", "setup", "measurements", "path", "pose"])
def test_mutated_inputs_fail_cleanly_from_the_command_line(tmp_path, kind):
    """One case per reader through ``calib ...`` with tests/badinput.py's runner and its contract:
    one ``calib: error:`` line and a documented exit code, or exit 0 with strict JSON; no traceback
    or warning; inputs unchanged; no temporary left."""
    target = next(t for t in TARGETS if t.kind == kind)
    rng = random.Random(f"{SEED}-cli-{kind}")
    for i in range(1):
        folder = tmp_path / str(i)
        folder.mkdir()
        data, names = fuzz.mutate(target.seed.encode("utf-8"), rng)
        (folder / target.filename).write_bytes(data)
        args = fuzz.cli_args(kind, target.filename, folder)
        proc = run_calib(*args, cwd=folder, timeout=120)
        context = f"{names}: calib {' '.join(args)}\nexit {proc.returncode}\n{proc.stderr}"
        assert proc.returncode in (EXIT_OK, EXIT_PARTIAL, EXIT_INPUT, EXIT_DEGENERATE), context
        assert "Traceback" not in proc.stderr and not re.search(r"\w+Warning\b", proc.stderr), context
        if proc.returncode in (EXIT_INPUT, EXIT_DEGENERATE):
            lines = proc.stderr.splitlines()
            assert len(lines) == 1 and lines[0].startswith("calib: error: "), context
        elif "--json" in args:
            out = proc.stdout
            json.loads(out[out.index("{"):out.rindex("}") + 1], parse_constant=lambda c: pytest.fail(c))
        assert (folder / target.filename).read_bytes() == data, context
        assert not list(folder.rglob(".calib-*.tmp")), context


def test_the_classifier_sees_failures(tmp_path, monkeypatch):
    """The classifier is not blind: a traceback, a warning, a changed input and non-strict JSON
    are each reported as such."""
    import warnings

    target = next(t for t in TARGETS if t.kind == "pose")
    seed = target.seed.encode()

    def raises(kind, path, folder):
        raise KeyError("x")

    def warns(kind, path, folder):
        warnings.warn("overflow", RuntimeWarning, stacklevel=2)
        return True, None

    def changes(kind, path, folder):
        with open(path, "ab") as fh:
            fh.write(b" ")
        return True, None

    def nan_json(kind, path, folder):
        return True, '{"a": NaN}'

    for reader, outcome in ((raises, "traceback"), (warns, "warning"), (changes, "changed"), (nan_json, "bad-json")):
        monkeypatch.setattr(fuzz, "_read", reader)
        assert fuzz.run_case(target, seed, tmp_path)["outcome"] == outcome, outcome
