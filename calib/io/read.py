"""Hardened reading of every input file: YAML, JSON and text tables (CSV, Tsai's points).

Every reader of calib goes through here, so that one set of limits holds for every file
(docs/file-formats.md, "Limits"):

- a size cap (:data:`MAX_DOCUMENT_BYTES` for YAML and JSON, :data:`MAX_TABLE_BYTES` for
  tables), checked before the file is read;
- strict UTF-8 (a byte-order mark is allowed): an invalid byte is reported with its offset;
- a line-length cap for tables (:data:`MAX_LINE_CHARS`), so that no CSV field reaches the
  csv module's own limit;
- YAML: no aliases (``*name``), nesting at most :data:`MAX_NESTING` deep, a bad tag's value
  (``!!int x``) reported with its line, mapping keys made text;
- YAML and JSON: every number finite and at most :data:`~calib.checks.NUMBER_LIMIT` in
  magnitude, so that no value read can overflow the arithmetic that follows.

Every failure is an :class:`~calib.errors.InputError` of one line that names the file (and the
line or byte); it never shows more of the file than a short key or value cut at 40 characters
(:func:`~calib.checks.brief`).
"""

from __future__ import annotations

import json
import math
import os
import re

import yaml

from ..checks import NUMBER_LIMIT, brief
from ..errors import InputError

#: Largest YAML or JSON input, bytes (256 KiB; calib's camera, mask, setup and pose files are a
#: few kilobytes).
MAX_DOCUMENT_BYTES = 256 * 1024
#: Largest table (points, robot poses, slit measurements and paths), bytes (256 MiB: some 4 million points).
MAX_TABLE_BYTES = 256 << 20
#: Largest OpenCV FileStorage camera file, bytes (4 MiB; OpenCV's own parser reads it).
MAX_FILESTORAGE_BYTES = 4 << 20
#: Longest line of a table, characters.
MAX_LINE_CHARS = 65536
#: Deepest nesting of YAML or JSON lists and mappings.
MAX_NESTING = 64

_FLOAT_12 = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")


def read_bytes(path: str | os.PathLike, source: str, limit: int) -> bytes:
    """The bytes of ``path``, refused over ``limit`` bytes before they are read.

    Raises
    ------
    InputError
        Unreadable, or larger than ``limit``; the message starts with ``source``.
    """
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > limit:
                raise InputError(f"the file is {size:,} bytes, over the limit of {limit:,} bytes", source)
            raw = fh.read(limit + 1)  # a FIFO or device has no size: read one byte past the limit
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", source) from None
    if len(raw) > limit:
        raise InputError(f"the file is over the limit of {limit:,} bytes", source)
    return raw


def decode_utf8(raw: bytes, source: str) -> str:
    """``raw`` as strict UTF-8 text (a leading byte-order mark dropped).

    Raises
    ------
    InputError
        "not UTF-8: byte 0xff at byte offset K (line L)".
    """
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputError(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at byte offset {exc.start} "
                         f"(line {line})", source) from None


def read_text(path: str | os.PathLike, source: str, limit: int = MAX_TABLE_BYTES,
              max_line: int | None = MAX_LINE_CHARS) -> str:
    """The text of a file: :func:`read_bytes`, :func:`decode_utf8` and, unless ``max_line`` is
    None, every line at most ``max_line`` characters."""
    text = decode_utf8(read_bytes(path, source, limit), source)
    if max_line is not None and len(text) > max_line:
        for no, line in enumerate(text.splitlines(), start=1):
            if len(line) > max_line:
                raise InputError(f"line {no} is {len(line):,} characters long, over the limit of "
                                 f"{max_line:,}", source)
    return text


def csv_fields(line: str, no: int) -> list:
    """The fields of one CSV line (as ``csv.reader`` splits it), any csv error an InputError."""
    import csv  # here: a command that reads no table does not import it

    try:
        return next(csv.reader([line]), [])
    except csv.Error as exc:
        raise InputError(f"line {no}: not valid CSV ({exc})") from None


def check_number(v, where: str):
    """``v`` (an int or a float just read) if finite and at most :data:`NUMBER_LIMIT` in
    magnitude; else an InputError naming ``where``."""
    if isinstance(v, float) and not math.isfinite(v):
        raise InputError(f"{where}: non-finite number {v!r}")
    if abs(v) > NUMBER_LIMIT:
        shown = f"{v:.6g}" if isinstance(v, float) or v.bit_length() < 1000 else f"of {len(str(v))} digits"
        raise InputError(f"{where}: the number {shown} is out of range (|value| <= {NUMBER_LIMIT:g})")
    return v


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """PyYAML's safe loader (libyaml's parser where installed) with YAML 1.2 floats (``-6e-4``
    and ``1e10`` are numbers; YAML 1.1 needs a dot and a signed exponent), checked numbers,
    text keys, and a bad tag's error as a YAML error with its line."""

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except yaml.YAMLError:
            raise
        except (ValueError, TypeError, OverflowError, AttributeError, KeyError, IndexError):
            raise yaml.constructor.ConstructorError(
                None, None, f"the value tagged {brief(node.tag)[1:-1]} is not valid", node.start_mark) from None

    def construct_mapping(self, node, deep=False):
        """SafeConstructor's mapping with text keys; an error in a value names its key."""
        if not isinstance(node, yaml.MappingNode):  # e.g. !!map [1, 2]
            raise yaml.constructor.ConstructorError(None, None, f"expected a mapping, found a {node.id}",
                                                    node.start_mark)
        self.flatten_mapping(node)
        out = {}
        for key_node, value_node in getattr(node, "value", ()):
            key = self.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                raise yaml.constructor.ConstructorError(None, None, "a mapping key is a list or a mapping",
                                                        key_node.start_mark) from None
            try:
                value = self.construct_object(value_node, deep=deep)
            except yaml.constructor.ConstructorError as exc:
                if exc.context is None and isinstance(key, str) and exc.problem_mark is value_node.start_mark:
                    exc.problem = f"`{brief(key)[1:-1]}`: {exc.problem}"
                raise
            out[key if isinstance(key, str) else str(key)] = value
        return out

    def _number(self, node, value):
        try:
            return check_number(value, "YAML")
        except InputError as exc:
            raise yaml.constructor.ConstructorError(None, None, exc.detail.split(": ", 1)[1],
                                                    node.start_mark) from None

    def construct_yaml_int(self, node):
        digits = len(str(node.value).lstrip("+-"))
        if digits > 40:  # before int(): Python refuses to convert over 4300 digits, slowly
            raise yaml.constructor.ConstructorError(None, None, f"an integer of {digits} digits is out of range "
                                                    f"(|value| <= {NUMBER_LIMIT:g})", node.start_mark)
        return self._number(node, super().construct_yaml_int(node))

    def construct_yaml_float(self, node):
        return self._number(node, super().construct_yaml_float(node))


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+.0123456789"))
_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_yaml_float)


def _check_events(text: str) -> None:
    """Refuse aliases and nesting deeper than :data:`MAX_NESTING` from the parser's events,
    before anything is built (a few aliases can stand for billions of values)."""
    depth = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.AliasEvent):
            raise yaml.YAMLError(f"line {event.start_mark.line + 1}: YAML aliases (*name) are not allowed")
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            depth += 1
            if depth > MAX_NESTING:
                raise yaml.YAMLError(f"line {event.start_mark.line + 1}: nested deeper than {MAX_NESTING} "
                                     "levels")
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            depth -= 1


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """A YAML error in one line, without the file's text (PyYAML's snippet of the file is dropped)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if problem is None:
        return " ".join(str(exc).split())
    where = f" at line {mark.line + 1}" if mark is not None else ""
    if "maximum nesting depth" in problem:  # libyaml's own cap (1000), met before MAX_NESTING is counted
        return f"line {mark.line + 1 if mark is not None else 1}: nested deeper than {MAX_NESTING} levels"
    if isinstance(exc, yaml.constructor.ConstructorError) and mark is not None:
        return f"line {mark.line + 1}: {' '.join(problem.split())}"
    return f"not valid YAML{where}: {' '.join(problem.split())}"


def parse_yaml(text: str, source: str | None = None):
    """Parse YAML text under the limits of this module (see the module docstring).

    Raises
    ------
    InputError
        Not valid YAML, an alias, too deep, a bad tag, a number out of range: one line with the
        line number, naming ``source`` when given.
    """
    try:
        _check_events(text)
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise InputError(_yaml_problem(exc), source) from None
    except RecursionError:  # not reached after _check_events; kept so that no input gives a traceback
        raise InputError(f"nested deeper than {MAX_NESTING} levels", source) from None
    except (ValueError, TypeError, AttributeError, KeyError, IndexError, OverflowError) as exc:
        # a constructor's error after its first value (PyYAML builds collections in two steps)
        raise InputError(f"not valid YAML: {type(exc).__name__} while building a value", source) from None


def safe_load_yaml(text: str):
    """YAML text parsed with YAML 1.2 numbers, no object construction and the limits of this
    module: :func:`parse_yaml` without a source (raises InputError)."""
    return parse_yaml(text)


def read_document(path: str | os.PathLike, source: str, limit: int = MAX_DOCUMENT_BYTES) -> str:
    """The text of a YAML or JSON file: at most ``limit`` bytes, strict UTF-8."""
    return decode_utf8(read_bytes(path, source, limit), source)


def load_yaml(path: str | os.PathLike, source: str):
    """Read and parse a YAML file (:func:`read_document`, :func:`parse_yaml`); ``None`` for an empty file."""
    return parse_yaml(read_document(path, source), source)


def _json_int(text: str) -> int:
    if len(text.lstrip("-")) > 40:
        raise InputError(f"an integer of {len(text)} digits is out of range "
                         f"(|value| <= {NUMBER_LIMIT:g})")
    try:
        return check_number(int(text), "JSON")
    except InputError as exc:
        raise InputError(exc.detail.split(": ", 1)[1]) from None


def _json_float(text: str) -> float:
    try:
        return check_number(float(text), "JSON")
    except InputError as exc:
        raise InputError(exc.detail.split(": ", 1)[1]) from None


def _json_constant(name: str):
    raise InputError(f"JSON: {name} is not a number (strict JSON has no NaN or Infinity)")


def _json_depth(text: str) -> int:
    """The deepest nesting of lists and objects in JSON text (strings skipped)."""
    import numpy as np

    bare = re.sub(r'"(?:[^"\\]|\\.)*"', '""', text).encode("utf-8", "replace")
    a = np.frombuffer(bare, dtype=np.uint8)
    step = np.isin(a, (ord("["), ord("{"))).astype(np.int64) - np.isin(a, (ord("]"), ord("}")))
    return int(np.cumsum(step).max(initial=0))


def load_json(path: str | os.PathLike, source: str, limit: int = MAX_DOCUMENT_BYTES):
    """Read and parse a JSON file under the limits of this module: strict JSON (no NaN,
    Infinity), numbers in range, nesting at most :data:`MAX_NESTING`, at most ``limit`` bytes
    (default :data:`MAX_DOCUMENT_BYTES`)."""
    text = read_document(path, source, limit)
    try:
        if _json_depth(text) > MAX_NESTING:
            raise InputError(f"nested deeper than {MAX_NESTING} levels")
        return json.loads(text, parse_int=_json_int, parse_constant=_json_constant,
                          parse_float=_json_float)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", source) from None
    except InputError as exc:
        raise exc.with_source(source) from None
    except RecursionError:
        raise InputError(f"nested deeper than {MAX_NESTING} levels", source) from None
