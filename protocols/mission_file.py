"""Reading a mission file for people: YAML (or JSON) with the line of every field, and error sentences.

The YAML is composed into its node tree once, so that a pydantic error location such as
``('vehicles', 2, 'initial_position_m')`` can be reported as
``missions/x.yaml:14: vehicles[2].initial_position_m: ...``.

A file is input from anyone, so it is read within limits that are checked before (or while) it
is parsed, never after: at most :data:`MAX_FILE_BYTES` from a regular file (FIFOs, devices and
directories are refused without waiting on them), at most :data:`MAX_DEPTH` levels of nesting
(PyYAML's composer and ``json`` recurse once per level: 3,000 levels were a ``RecursionError``)
and at most :data:`MAX_NODES` values once aliases are expanded (a "billion laughs" file of 1 kB
composes as a small graph but expands to 10⁹ values in the validation, which ran out of memory
at 3.5 GB). Each limit is a one-line :class:`~protocols.errors.UserError` naming the file. The
largest mission shipped (missions/, 4 kB) is far inside every limit.
"""

from __future__ import annotations

import json
import os
import re
import stat
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from protocols.errors import UserError

Location = tuple[str | int, ...]

MAX_FILE_BYTES = 512 * 1024
"""A mission or world file's largest size, bytes (512 KiB: 130 times the largest shipped mission)."""
MAX_DEPTH = 32
"""The deepest nesting of mappings and lists (a mission needs 6)."""
MAX_NODES = 100_000
"""The most values (scalars, mappings, lists) a file may hold with its aliases expanded.

Reading costs about 5 µs per value (libyaml's parser, PyYAML's constructor, these checks), so a
file at this limit is read in about half a second; 200 polygons of 64 vertices are 40,000 values.
"""

_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')
_JSON_BRACKETS = re.compile(r"[\[\]{}]")
_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def read_bounded_text(path: Path, what: str) -> str:
    """The text of a regular file of at most :data:`MAX_FILE_BYTES`, read without blocking.

    The file is opened non-blocking and checked with ``fstat`` on the open descriptor (so the
    check and the read are of the same file): a FIFO nobody writes to would otherwise block the
    open or the read forever, and ``/dev/zero`` never ends.

    Args:
        path: the file.
        what: what the file is, for the messages (``mission file``, ``world file``).

    Raises:
        UserError: missing, not a regular file, too large, unreadable, or not UTF-8.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as error:
        reason = f"no such {what}" if isinstance(error, FileNotFoundError) else error.strerror
        raise UserError(f"{path}: cannot read it: {reason}.") from error
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((name for test, name in _FILE_KINDS if test(mode)), "a device")
            raise UserError(f"{path}: is {kind}, not a {what}; give the path of a regular file.")
        with os.fdopen(fd, "rb", closefd=False) as stream:
            data = stream.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise UserError(f"{path}: cannot read the {what} ({error.strerror}).") from error
    finally:
        os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise UserError(
            f"{path}: the {what} is larger than {MAX_FILE_BYTES // 1024} KiB; a mission needs a few kB."
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise UserError(f"{path}: the {what} is not UTF-8 text (byte {error.start}).") from error


# libyaml's parser when PyYAML has it: the pure-Python one reads about 30 kB/s of flow-style YAML,
# so a 1 MiB file took 33 s before this module refused it.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _yaml_limit(text: str) -> str | None:
    """Why a YAML text is beyond the limits (nesting, values with aliases expanded), or None.

    Runs over the parser's events, which come without recursion, before anything is composed:
    each scalar and collection counts one value and each alias the values of what it names, so a
    "billion laughs" file is refused at its first level that crosses :data:`MAX_NODES`.
    """
    total = 0
    open_collections: list[tuple[int, str | None]] = []  # (values before it, its anchor)
    sizes: dict[str, int] = {}  # anchor -> values of the anchored node, aliases expanded
    for event in yaml.parse(text, Loader=_LOADER):
        if isinstance(event, yaml.AliasEvent):
            size = sizes.get(event.anchor)
            if size is None:
                if any(anchor == event.anchor for _, anchor in open_collections):
                    line = event.start_mark.line + 1
                    return f"line {line}: alias *{event.anchor} names a node that contains it"
                continue  # an undefined alias: the composer says so
            total += size
        elif isinstance(event, yaml.ScalarEvent):
            total += 1
            if event.anchor is not None:
                sizes[event.anchor] = 1
        elif isinstance(event, yaml.CollectionStartEvent):
            open_collections.append((total, event.anchor))
            total += 1
            if len(open_collections) > MAX_DEPTH:
                return f"line {event.start_mark.line + 1}: nested deeper than {MAX_DEPTH} levels"
        elif isinstance(event, yaml.CollectionEndEvent) and open_collections:
            before, anchor = open_collections.pop()
            if anchor is not None:
                sizes[anchor] = total - before
        if total > MAX_NODES:
            return f"line {event.start_mark.line + 1}: more than {MAX_NODES} values (aliases expanded)"
    return None


def _parse_yaml(text: str, source: Path) -> tuple[object, yaml.Node | None]:
    """The data and node tree of a YAML document, within the limits.

    Raises:
        UserError: not YAML, several documents, a limit exceeded, or a value PyYAML cannot build
            (a timestamp such as 2024-13-45, an integer of more than 4300 digits).
    """
    loader = _LOADER(text)
    try:
        limit = _yaml_limit(text)
        if limit is not None:
            raise UserError(f"{source}: refused, {limit}.")
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        problem = getattr(error, "problem", None) or "syntax error"
        if mark is None:
            raise UserError(f"{source}: not valid YAML: {problem}.") from error
        line = mark.line + 1
        raise UserError(
            f"{source}:{line}: not valid YAML: {problem} (line {line}, column {mark.column + 1})."
        ) from error
    except (ValueError, TypeError, OverflowError) as error:
        raise UserError(f"{source}: not valid YAML: a value cannot be read ({error}).") from None
    finally:
        loader.dispose()
    return data, node


def _parse_json(text: str, source: Path) -> object:
    """JSON data, its nesting checked first by a linear scan (``json`` recurses per level)."""
    depth = deepest = 0
    for bracket in _JSON_BRACKETS.findall(_JSON_STRING.sub("", text)):
        depth += 1 if bracket in "[{" else -1
        deepest = max(deepest, depth)
    if deepest > MAX_DEPTH:
        raise UserError(f"{source}: refused, nested deeper than {MAX_DEPTH} levels.")
    try:
        return json.loads(text) if text.strip() else None
    except json.JSONDecodeError as error:
        raise UserError(f"{source}:{error.lineno}: not valid JSON: {error.msg}.") from error
    except (ValueError, RecursionError) as error:
        raise UserError(f"{source}: not valid JSON: a value cannot be read ({error}).") from None


def read_bounded_document(path: str | Path, what: str) -> tuple[object, yaml.Node | None]:
    """Read and parse a YAML (or, ending in ``.json``, JSON) file within this module's limits.

    Returns:
        The data (None for an empty file) and, for YAML, its node tree (line numbers).

    Raises:
        UserError: see :func:`read_bounded_text`, :func:`_parse_yaml` and :func:`_parse_json`.
    """
    file_path = Path(path)
    text = read_bounded_text(file_path, what)
    if file_path.suffix.lower() == ".json":
        return _parse_json(text, file_path), None
    return _parse_yaml(text, file_path)


@dataclass(frozen=True)
class Document:
    """A parsed mission file: its data and the 1-based line of each field path (keys as text)."""

    path: Path
    data: object
    lines: dict[tuple[str, ...], int] = field(default_factory=dict)


def _index_lines(
    node: yaml.Node, prefix: tuple[str, ...], lines: dict[tuple[str, ...], int], duplicates: list[str]
) -> None:
    """Record the 1-based line of every field path below ``prefix``; note keys given twice.

    A mapping entry's line is its key's. YAML itself would silently keep the last of a repeated key.
    """
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = (*prefix, str(key_node.value))
            line = key_node.start_mark.line + 1
            if key in lines:
                duplicates.append(f"line {line}: {'.'.join(key)} (first on line {lines[key]})")
                continue
            lines[key] = line
            _index_lines(value_node, key, lines, duplicates)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            lines[(*prefix, str(index))] = item.start_mark.line + 1
            _index_lines(item, (*prefix, str(index)), lines, duplicates)


def read_mission_document(path: str | Path) -> Document:
    """Read and parse a mission file; JSON when it ends in ``.json``, otherwise YAML.

    Raises:
        UserError: the file is missing or unreadable, not a regular file, beyond a limit of this
            module, not valid YAML/JSON, or empty.
    """
    file_path = Path(path)
    data, node = read_bounded_document(file_path, "mission file")
    lines: dict[tuple[str, ...], int] = {}
    if node is not None:
        duplicates: list[str] = []
        lines[()] = node.start_mark.line + 1
        _index_lines(node, (), lines, duplicates)
        if duplicates:
            raise UserError(
                f"{file_path}: keys given twice (only the last would count): {'; '.join(duplicates)}."
            )
    if data is None:
        raise UserError(f"{file_path}: the mission file is empty.")
    if not isinstance(data, dict):
        raise UserError(
            f"{file_path}: the top level must be a mapping of mission fields, not a {type(data).__name__}."
        )
    return Document(path=file_path, data=data, lines=lines)


def resolve_location(data: object, location: Sequence[str | int]) -> Location:
    """The part of a pydantic error location that names fields of the file.

    Pydantic adds the tags of unions (``'circle'``, ``'function-after[...]'``) to locations; they
    are dropped. A last element that is not in the data is kept: it is the name of a missing field.
    """
    resolved: list[str | int] = []
    current = data
    for position, part in enumerate(location):
        if isinstance(current, dict) and part in current:
            resolved.append(part)
            current = current[part]
        elif isinstance(current, dict) and str(part) in {str(k) for k in current}:
            key = next(k for k in current if str(k) == str(part))
            resolved.append(key)
            current = current[key]
        elif isinstance(current, list) and isinstance(part, int) and 0 <= part < len(current):
            resolved.append(part)
            current = current[part]
        elif position == len(location) - 1 and isinstance(current, dict | list):
            resolved.append(part)  # a missing field, or a missing item of a short list
    return tuple(resolved)


def format_path(location: Location) -> str:
    """``('vehicles', 2, 'initial_position_m')`` as ``vehicles[2].initial_position_m``."""
    text = ""
    for part in location:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text or "(top level)"


def describe(document: Document, location: Location, message: str) -> str:
    """One line for one problem: ``file:line: field.path: message``."""
    line = None
    for end in range(len(location), -1, -1):
        line = document.lines.get(tuple(str(part) for part in location[:end]))
        if line is not None:
            break
    where = f"{document.path}:{line}" if line is not None else str(document.path)
    return f"{where}: {format_path(location)}: {message}"
