"""The fuzz test: every input reader of calib on seeded mutations of a valid file (synth/fuzz.py)
gives a clean one-line calib error or a valid result, within the hang bound, with no traceback,
no Python warning, the input unchanged, and strict JSON. A fixed seed and a small budget; the
study ``python -m synth.study fuzz --cases N`` runs it long."""

from __future__ import annotations

import random

import pytest

from synth import fuzz

TARGETS = fuzz.targets()
#: In-process cases per reader (CI budget) and the seed.
PER_TARGET, SEED = 16, 20211225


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
    """One case per reader through ``calib ...`` (the contract of tests/badinput.py: one
    ``calib: error:`` line with exit 3 or 4, or exit 0 with strict JSON; inputs unchanged)."""
    target = next(t for t in TARGETS if t.kind == kind)
    rng = random.Random(f"{SEED}-cli-{kind}")
    data, names = fuzz.mutate(target.seed.encode("utf-8"), rng)
    r = fuzz.run_cli_case(target, data, tmp_path)
    assert r["outcome"] in ("clean", "ok"), (names, r)
    assert r["exit"] in (0, 1, 3, 4)
    assert not list(tmp_path.rglob(".calib-*.tmp"))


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
