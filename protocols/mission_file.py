"""Reading a mission file for people: YAML (or JSON) with the line of every field, and error sentences.

The YAML is composed into its node tree once, so that a pydantic error location such as
``('vehicles', 2, 'initial_position_m')`` can be reported as
``missions/x.yaml:14: vehicles[2].initial_position_m: ...``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from protocols.errors import UserError

Location = tuple[str | int, ...]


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
        UserError: the file is missing or unreadable, not valid YAML/JSON, or empty.
    """
    file_path = Path(path)
    try:
        text = file_path.read_text(encoding="utf-8")
    except FileNotFoundError as error:
        raise UserError(f"{file_path}: no such mission file.") from error
    except (OSError, UnicodeDecodeError) as error:
        raise UserError(f"{file_path}: cannot read the mission file ({error}).") from error
    lines: dict[tuple[str, ...], int] = {}
    if file_path.suffix.lower() == ".json":
        try:
            data = json.loads(text) if text.strip() else None
        except json.JSONDecodeError as error:
            raise UserError(f"{file_path}:{error.lineno}: not valid JSON: {error.msg}.") from error
    else:
        try:
            node = yaml.compose(text, Loader=yaml.SafeLoader)
            data = yaml.safe_load(text)
        except yaml.YAMLError as error:
            mark = getattr(error, "problem_mark", None)
            line = f":{mark.line + 1}" if mark is not None else ""
            problem = getattr(error, "problem", None) or "syntax error"
            raise UserError(f"{file_path}{line}: not valid YAML: {problem}.") from error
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
