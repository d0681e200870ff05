"""The documentation cannot drift from the code.

- Every ```python block of README.md and docs/ runs (blocks tagged ```python no-run are the
  only exceptions: signature listings). The blocks of one page run in order in one
  namespace, from a scratch folder that sees the repository's samples/ and tests/ by path.
  A ```output block right after a python block must equal what that block printed.
- The README's excerpt of `calib demo` is the real output of `calib demo`, row by row, to the
  printed digits.
- Every "$ command" transcript prints what the page shows.
- The README's examples run, one per command.
- Their `calib` is this interpreter's ``-m calib.cli`` on the checkout, whatever `calib` command
  PATH holds, if any.
- docs/cli.md is what docs/make_cli_reference.py generates from the argparse parsers, and the
  import graph of docs/development.md what docs/make_import_graph.py draws.
- Every relative link between the pages points at a file that exists, and at a heading that
  exists in it.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = sorted([ROOT / "README.md", *DOCS.rglob("*.md")])
FENCE = re.compile(r"^```(.*)$")


@pytest.fixture(scope="session")
def shell_env(tmp_path_factory) -> dict:
    """The environment of the documentation's shell commands: `calib` is ``sys.executable -m
    calib.cli`` on this checkout (a script in a folder put first on PATH), so that they run
    whether or not a `calib` command is installed, and run the code under test."""
    folder = tmp_path_factory.mktemp("bin")
    script = folder / "calib"
    script.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m calib.cli "$@"\n', encoding="utf-8")
    script.chmod(0o755)
    return dict(os.environ, PATH=str(folder) + os.pathsep + os.environ.get("PATH", ""),
                PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def fenced_blocks(text: str) -> list[tuple[str, str, int]]:
    """(info string, body, line number of the opening fence) of every fenced block.

    Fences may be indented (blocks inside list items); the body is dedented."""
    blocks, info, body, start = [], None, [], 0
    for n, line in enumerate(text.splitlines(), 1):
        m = FENCE.match(line.strip())
        if info is None:
            if m:
                info, body, start = m.group(1).strip(), [], n
        elif m and not m.group(1).strip():
            blocks.append((info, textwrap.dedent("\n".join(body)) + "\n", start))
            info = None
        else:
            body.append(line)
    assert info is None, f"unclosed fence at line {start}"
    return blocks


def test_fences_parse_on_a_known_page():
    blocks = fenced_blocks("a\n```python\nx = 1\n```\n\n```output\n1\n```\n  ```sh\n  ls\n  ```\n")
    assert blocks == [("python", "x = 1\n", 2), ("output", "1\n", 6), ("sh", "ls\n", 9)]


def python_examples(page: Path) -> list[tuple[str, str | None, int]]:
    """(code, expected output or None, line) of the runnable python blocks of a page."""
    blocks = fenced_blocks(page.read_text(encoding="utf-8"))
    out = []
    for i, (info, body, line) in enumerate(blocks):
        words = info.split()
        if not words or words[0] != "python" or "no-run" in words[1:]:
            continue
        expected = blocks[i + 1][1] if i + 1 < len(blocks) and blocks[i + 1][0] == "output" else None
        out.append((body, expected, line))
    return out


RUNNER = r'''
import contextlib, io, json, sys
blocks = json.load(open(sys.argv[1]))
namespace = {"__name__": "__main__"}
printed = []
for code, line in blocks:
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        exec(compile(code, f"{sys.argv[2]}:{line}", "exec"), namespace)
    printed.append(buffer.getvalue())
json.dump(printed, open(sys.argv[3], "w"))
'''


@pytest.mark.parametrize("page", [p for p in PAGES if python_examples(p)], ids=lambda p: str(p.relative_to(ROOT)))
def test_python_examples_run_and_print_what_the_page_shows(page, tmp_path):
    examples = python_examples(page)
    for name in ("samples", "tests"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    (tmp_path / "blocks.json").write_text(json.dumps([[code, line] for code, _, line in examples]))
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               PYTHONWARNINGS="error")
    proc = subprocess.run([sys.executable, "-c", RUNNER, "blocks.json", str(page.relative_to(ROOT)), "printed.json"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    printed = json.loads((tmp_path / "printed.json").read_text())
    for (_, expected, line), got in zip(examples, printed):
        if expected is not None:
            assert got.rstrip() == expected.rstrip(), f"{page.name}:{line}: the block printed\n{got}"


def test_every_page_with_python_is_checked():
    """A python block must either run or say no-run: an unknown tag would skip it silently."""
    for page in PAGES:
        for info, _, line in fenced_blocks(page.read_text(encoding="utf-8")):
            words = info.split()
            if words and words[0] in ("python", "py", "pycon", "python3"):
                assert words[0] == "python" and set(words[1:]) <= {"no-run"}, f"{page.name}:{line}: ```{info}"


def transcripts(page: Path) -> list[tuple[int, list[tuple[str, list[str]]]]]:
    """Shell transcripts of a page: (line, [(command, expected output lines)]) of every
    plain fenced block whose first line starts with "$ ". A command may continue on the next
    line after a backslash; an output line "..." stands for any number of lines."""
    out = []
    for info, body, line in fenced_blocks(page.read_text(encoding="utf-8")):
        lines = body.splitlines()
        if info not in ("", "console") or not lines or not lines[0].startswith("$ "):
            continue
        steps, i = [], 0
        while i < len(lines):
            command = lines[i][2:]
            while command.endswith("\\"):
                i += 1
                command = command[:-1] + lines[i].strip()
            i += 1
            expected = []
            while i < len(lines) and not lines[i].startswith("$ "):
                expected.append(lines[i])
                i += 1
            steps.append((command, expected))
        out.append((line, steps))
    return out


def _line_matches(expected: str, got: str) -> bool:
    """Equal, where "..." inside the expected line stands for any text (a value that is
    rounding noise, such as the condition number of a singular system)."""
    pattern = ".*".join(re.escape(part) for part in expected.split("..."))
    return re.fullmatch(pattern, got) is not None


def _matches(expected: list[str], got: list[str]) -> bool:
    """Line by line, trailing spaces ignored; an expected line "..." matches any run of lines."""
    expected = [e.rstrip() for e in expected]
    got = [g.rstrip() for g in got]
    if not expected:
        return not got
    if expected[0] == "...":
        return any(_matches(expected[1:], got[k:]) for k in range(len(got) + 1))
    return bool(got) and _line_matches(expected[0], got[0]) and _matches(expected[1:], got[1:])


def test_transcript_matching():
    assert _matches(["a", "...", "d"], ["a", "b", "c", "d"])
    assert not _matches(["a", "...", "d"], ["a", "b", "c", "e"])
    assert not _matches(["a"], ["a", "b"])
    assert _matches(["rank 7 (condition number ...) from 5"], ["rank 7 (condition number 3.82e+16) from 5"])
    assert not _matches(["rank 7 (condition ...)"], ["rank 6 (condition 1)"])


TRANSCRIPTS = [(page, line, steps) for page in PAGES for line, steps in transcripts(page)]


@pytest.mark.parametrize("page, line, steps", TRANSCRIPTS,
                         ids=[f"{p.relative_to(ROOT)}:{n}" for p, n, _ in TRANSCRIPTS])
def test_shell_transcripts_print_what_the_page_shows(page, line, steps, tmp_path, shell_env):
    """Every "$ command" transcript in the documentation, run from a scratch folder that sees
    samples/ and tests/, prints (stdout and stderr together) what the page shows."""
    for name in ("samples", "tests"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    for command, expected in steps:
        proc = subprocess.run(["bash", "-c", f"{{ {command}\n}} 2>&1"], cwd=tmp_path, env=shell_env,
                              capture_output=True, text=True, timeout=600)
        got = proc.stdout.splitlines()
        assert _matches(expected, got), f"{page.name}:{line}: $ {command}\n" + "\n".join(got)


def test_some_transcripts_are_checked():
    assert len(TRANSCRIPTS) >= 5


def _demo_excerpt() -> list[str]:
    """The table rows of the `calib demo` excerpt in the README's Quick start."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = text[text.index("## Quick start"):]
    quick = quick[:quick.index("\n## ", 1)]
    excerpt = [body for info, body, _ in fenced_blocks(quick) if info == "" and "calib demo" in body]
    assert len(excerpt) == 1, "the Quick start holds one excerpt of the demo output"
    return [line for line in excerpt[0].splitlines() if line.strip()]


def test_readme_demo_excerpt_is_the_real_output():
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "demo"], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    real = [" ".join(line.split()) for line in proc.stdout.splitlines()]
    rows = _demo_excerpt()
    numeric = [row for row in rows if re.search(r"-?\d+\.\d{3}", row)]
    assert len(numeric) >= 9, "the excerpt shows the result tables"
    for row in rows:
        assert " ".join(row.split()) in real, f"not in the output of calib demo: {row}"


def _readme_examples() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Examples"):]
    section = section[:section.index("\n## ", 1)]
    return [line for info, body, _ in fenced_blocks(section) if info == "sh"
            for line in body.splitlines() if line.strip() and not line.startswith("#")]


def test_readme_has_one_example_per_command():
    commands = {line.split()[1] for line in _readme_examples()}
    assert commands == {"extrinsics", "intrinsics", "render", "handeye", "rig", "slit", "demo", "export", "check"}


@pytest.mark.parametrize("command", _readme_examples())
def test_readme_example_runs(command, tmp_path, shell_env):
    """Each example of the README runs from the repository root (here a scratch folder that
    sees samples/ and tests/): exit code 0, no traceback, no warning. The render example
    writes the folder that the next one reads, so the two run together; so does the hand-eye
    example with the export and the check of the JSON it writes."""
    for name in ("samples", "tests"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    examples = _readme_examples()
    if command.startswith("calib extrinsics --camera cc/"):
        command = examples[examples.index(command) - 1] + " > /dev/null && " + command
    if command.startswith(("calib export handeye.json", "calib check --calibration handeye.json")):
        writer = next(line for line in examples if line.startswith("calib handeye") and "--json handeye.json" in line)
        command = writer + " > /dev/null && " + command
    proc = subprocess.run(["bash", "-c", command], cwd=tmp_path, env=shell_env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    assert proc.stdout.strip()


def _generator():
    spec = importlib.util.spec_from_file_location("make_cli_reference", DOCS / "make_cli_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cli_reference_is_the_generated_help():
    expected = _generator().render()
    assert (DOCS / "cli.md").read_text(encoding="utf-8") == expected, \
        "docs/cli.md is out of date: run python docs/make_cli_reference.py"


#: A parser's help as the reference lays it out, with COLUMNS=50: the usage wrapped between
#: whole groups, the help column set by the options and the subcommands' names alone. (Python
#: 3.13's own argparse breaks the group and puts the column two further right.)
FIXED_LAYOUT = """\
usage: calib tool [-h] --camera C.yaml
                  (--pts P [P ...] | --mask MASK.yaml)
                  [--json OUT]
                  COMMAND ...

positional arguments:
  COMMAND
    example           the paper's example
    correct-robot-path
                      correct a taught robot
                      path

options:
  -h, --help          show this help message and
                      exit
  --camera C.yaml
  --pts P [P ...]
  --mask MASK.yaml
  --json OUT
"""


def test_the_reference_layout_is_the_same_on_every_python(monkeypatch):
    import argparse

    monkeypatch.setenv("COLUMNS", "50")

    def parser():
        p = argparse.ArgumentParser(prog="calib tool")
        p.add_argument("--camera", required=True, metavar="C.yaml")
        group = p.add_mutually_exclusive_group(required=True)
        group.add_argument("--pts", nargs="+", metavar="P")
        group.add_argument("--mask", metavar="MASK.yaml")
        p.add_argument("--json", metavar="OUT")
        sub = p.add_subparsers(dest="cmd", metavar="COMMAND")
        sub.add_parser("example", help="the paper's example")
        sub.add_parser("correct-robot-path", help="correct a taught robot path")
        return p

    assert _generator().fixed_layout(parser()).format_help() == FIXED_LAYOUT
    if sys.version_info < (3, 13):  # the layout is argparse's own up to Python 3.12
        assert parser().format_help() == FIXED_LAYOUT


def _graph_script():
    spec = importlib.util.spec_from_file_location("make_import_graph", DOCS / "make_import_graph.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_import_graph_picture_is_current():
    script = _graph_script()
    current = (DOCS / "development.md").read_text(encoding="utf-8")
    assert script.updated(current, script.render()) == current, \
        "the import graph in docs/development.md is out of date: run python docs/make_import_graph.py"


def test_the_import_graph_picture_shows_every_room_on_its_floor():
    script = _graph_script()
    graph = script.room_edges(script.module_edges())
    rooms = {p.name for p in (ROOT / "calib").iterdir() if (p / "__init__.py").exists() and p.name != "samples"}
    assert {f"calib/{r}/" for r in rooms} | {"calib/errors.py", "calib/transforms.py", "calib_synth/"} <= set(graph)
    floor = script.floors(graph)
    assert all(floor[t] < floor[r] for r in graph for t in graph[r])
    assert floor["calib/errors.py"] == 0 and floor["calib/cli/"] == max(floor.values())
    # floors and arrows of a known graph: a -> b -> c and a -> c, whose reduction drops a -> c
    toy = {"a": {"b", "c"}, "b": {"c"}, "c": set(), "d": {"c"}}
    assert script.floors(toy) == {"a": 2, "b": 1, "c": 0, "d": 1}
    assert script.reduction(toy) == {"a": {"b"}, "b": {"c"}, "c": set(), "d": {"c"}}
    assert script.room("calib.extrinsics.pose") == "calib/extrinsics/" and script.room("calib.errors") == \
        "calib/errors.py" and script.room("calib_synth.studies.crlb") == "calib_synth/" and script.room("calib") is None


def test_cli_reference_holds_every_command():
    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    for command in ("calib extrinsics", "calib intrinsics", "calib handeye", "calib render", "calib demo",
                    "calib slit pose", "calib slit example", "calib slit correct-path",
                    "python -m calib_synth.study speed"):
        assert f"## `{command}`" in text
        assert f"usage: {command}" in text


def slug(heading: str) -> str:
    """GitHub's anchor for a heading."""
    parts = re.split(r"(`[^`]*`)", heading.strip().lower())  # emphasis marks go; a code span keeps its _
    text = "".join(s[1:-1] if s.startswith("`") else re.sub(r"[*_]", "", s) for s in parts)
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def test_slug_is_githubs():
    assert slug("Recursive least squares (eqs 19–20)") == "recursive-least-squares-eqs-1920"
    assert slug("`python -m calib_synth.study`") == "python--m-calib_synthstudy"
    assert slug("The _emphasis_ and **strong**") == "the-emphasis-and-strong"
    assert slug("The sign of eq 6, and the branch of θ'") == "the-sign-of-eq-6-and-the-branch-of-θ"


def anchors(page: Path) -> set[str]:
    text = page.read_text(encoding="utf-8")
    in_code, out = False, set()
    for line in text.splitlines():
        if FENCE.match(line.strip()):
            in_code = not in_code
        elif not in_code and line.startswith("#"):
            out.add(slug(line.lstrip("#")))
    return out


LINK = re.compile(r"\]\(([^)\s]+)\)")


def prose(text: str) -> str:
    """The text without its fenced blocks."""
    in_code, out = False, []
    for line in text.splitlines():
        if FENCE.match(line.strip()):
            in_code = not in_code
        elif not in_code:
            out.append(line)
    return "\n".join(out)


def test_relative_links_point_at_existing_pages_and_headings():
    broken = []
    for page in PAGES + [ROOT / "CHANGELOG.md"]:
        text = prose(page.read_text(encoding="utf-8"))
        for target in LINK.findall(text):
            if re.match(r"[a-z]+:", target):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                broken.append(f"{page.relative_to(ROOT)}: no file {target}")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                broken.append(f"{page.relative_to(ROOT)}: no heading #{anchor} in {path or page.name}")
    assert not broken, "\n".join(broken)


def test_readme_is_short_and_cites_both_papers():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    text = " ".join(text.split())
    assert "The Position Estimation of a Body Using 2-D Slit Light Vision Sensors" in text
    assert "Determination of Camera System Orientation and Translation in Cartesian Coordinate" in text


#: References that users cannot follow: design notes, issue numbers, seed file names.
UNFOLLOWABLE = re.compile(r"[D]ESIGN|[Ii]ssue[- ]?#?\d|([Tt]he|[Tt]his) issue's|later issues?|\d{3}_[0-9a-f]{16}\.txt")


def test_no_reference_users_cannot_follow():
    """No design notes, issue numbers or seed file names in the user documentation."""
    for page in PAGES + [ROOT / "CHANGELOG.md"]:
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            assert not UNFOLLOWABLE.search(line), f"{page.relative_to(ROOT)}:{n}: {line}"


def test_no_reference_users_cannot_follow_in_the_code():
    """Docstrings and comments of the package, the simulator, the samples and the tests point to
    docs/ pages, never to design notes, issue numbers or seed file names."""
    this = Path(__file__).resolve()
    files = [f for folder in ("calib", "calib_synth", "samples", "tests") for f in sorted((ROOT / folder).rglob("*.py"))
             if f.resolve() != this]
    assert len(files) > 20
    found = [f"{f.relative_to(ROOT)}:{n}: {line.strip()}"
             for f in files for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1)
             if UNFOLLOWABLE.search(line)]
    assert not found, "\n".join(found)


def test_version_is_written_once():
    import calib

    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert re.search(r'^dynamic = \["version"\]', pyproject, re.M)
    assert re.search(r'^version = \{attr = "calib.__version__"\}', pyproject, re.M)
    assert not re.search(r'^version = "', pyproject, re.M)
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "--version"], capture_output=True, text=True)
    assert proc.stdout.strip() == f"calib {calib.__version__}"
