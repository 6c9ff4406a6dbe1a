"""The one YAML loader of the project: configs, run sidecars, parameter sets, sweep specs.

Every YAML file the package reads goes through :func:`load` (or :func:`parse` for text, or
:func:`load_typed` for a dataclass schema). Compared with ``yaml.safe_load`` it

* refuses a key written twice in one mapping (``yaml.safe_load`` keeps the last value
  silently); the keys brought in by a merge (``<<: *anchor``) may still be overridden;
* reads ``1e-3`` and ``2E5`` as numbers, as YAML 1.2 does (PyYAML's YAML 1.1 reads them as
  strings);
* reports a syntax error, a duplicated key, a character YAML does not allow, a file that is
  not UTF-8 or a document nested too deeply as one :class:`YamlError` (a ``ValueError``) whose
  message is one line naming the file, the line and the column;
* with :func:`load_typed`, checks the document against a dataclass schema (a mapping where a
  dataclass is expected, no unknown key, numbers where numbers are expected) and names the
  dotted field and the value, before handing the checked text to Drake's ``yaml_load_typed``.
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml

__all__ = ["YamlError", "check_schema", "load", "load_typed", "parse", "read_text"]


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # libyaml when available
    """Safe loader that also reads ``1e-3`` and ``2E5`` as numbers (YAML 1.2; YAML 1.1 wants a
    dot and a signed exponent, and PyYAML reads them as strings)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)
_MERGE_TAGS = ("tag:yaml.org,2002:merge", "tag:yaml.org,2002:value")


class YamlError(ValueError):
    """A YAML document that cannot be read.

    Attributes
    ----------
    file : str
        The file (or ``<string>`` for text).
    message : str
        What is wrong.
    line, column : int or None
        1-based position of the problem, when known.
    key, value : Any
        The key written twice (and its second value) for a duplicated key; the dotted field
        and its value for a schema error.
    """

    def __init__(self, file, message, *, line=None, column=None, key=None, value=None):
        self.file = str(file)
        self.message = " ".join(str(message).split())
        self.line, self.column, self.key, self.value = line, column, key, value
        where = self.file
        if line is not None:
            where += f": line {line}" + ("" if column is None else f", column {column}")
        super().__init__(f"{where}: {self.message}")

    def __reduce__(self):  # picklable (worker processes)
        return (_rebuild, (self.file, self.message, self.line, self.column, self.key, self.value))


def _rebuild(file, message, line, column, key, value):
    return YamlError(file, message, line=line, column=column, key=key, value=value)


def read_text(path: str | Path) -> str:
    """The text of ``path`` as UTF-8 (a byte-order mark is dropped).

    Raises ``OSError`` for a missing or unreadable file, :class:`YamlError` for bytes that are
    not UTF-8 (naming the line and the byte)."""
    data = Path(path).read_bytes()
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        column = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        bad = data[err.start : err.end].hex()
        raise YamlError(path, f"not UTF-8 text (byte 0x{bad})", line=line, column=column) from None


def _key_of(loader, node) -> Any:
    """The constructed key of a scalar key node (None for other keys: never compared)."""
    if not isinstance(node, yaml.ScalarNode):
        return None
    try:
        key = loader.construct_object(node, deep=True)
        hash(key)
    except (yaml.YAMLError, ValueError, TypeError, OverflowError):
        return None
    return key


def _check_duplicates(loader, root, source: str) -> None:
    """Every mapping of the node tree ``root`` has distinct keys (merge keys aside)."""
    stack, seen = [root], set()
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                stack.append(value_node)
                if key_node.tag in _MERGE_TAGS:
                    continue
                key = _key_of(loader, key_node)
                if key is None:
                    continue
                if key in first:
                    mark = key_node.start_mark
                    value = getattr(value_node, "value", None)
                    raise YamlError(
                        source,
                        f"key {key!r} written twice (first on line {first[key].line + 1}); "
                        "give each key once",
                        line=mark.line + 1,
                        column=mark.column + 1,
                        key=key,
                        value=value if isinstance(value, str) else None,
                    )
                first[key] = key_node.start_mark
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)


def _line_text(text: str, line: int | None, width: int = 60) -> str:
    """Line ``line`` (1-based) of ``text``, stripped and cut to ``width`` characters."""
    lines = text.splitlines()
    if line is None or not 1 <= line <= len(lines):
        return ""
    out = lines[line - 1].strip()
    return out if len(out) <= width else out[: width - 3] + "..."


def _position(text: str, index: int) -> tuple[int, int]:
    line = text.count("\n", 0, index) + 1
    return line, index - (text.rfind("\n", 0, index) + 1) + 1


def parse(text: str, source: str | Path = "<string>") -> Any:
    """The Python data of the YAML ``text`` (safe types only); see the module docstring.

    ``source`` names the text in error messages (its file)."""
    source = str(source)
    loader = _Loader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        _check_duplicates(loader, root, source)
        return loader.construct_document(root)
    except YamlError:
        raise
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        problem = err.problem or err.context or "invalid YAML"
        if err.context and err.problem:
            problem = f"{err.problem} ({err.context})"
        line = None if mark is None else mark.line + 1
        column = None if mark is None else mark.column + 1
        syntax = isinstance(err, yaml.scanner.ScannerError | yaml.parser.ParserError)
        kind = "YAML syntax error" if syntax else "invalid YAML"
        near = _line_text(text, line)
        message = f"{kind}: {problem}" + (f" near {near!r}" if near else "")
        raise YamlError(source, message, line=line, column=column, value=near or None) from None
    except yaml.reader.ReaderError as err:
        line, column = _position(text, err.position)
        what = f"character {err.character!r} is not allowed in YAML ({err.reason})"
        raise YamlError(source, what, line=line, column=column) from None
    except yaml.YAMLError as err:
        raise YamlError(source, f"invalid YAML: {err}") from None
    except RecursionError:
        raise YamlError(source, "YAML nested too deeply") from None
    except (ValueError, TypeError, OverflowError) as err:  # a tagged scalar: !!int abc
        raise YamlError(source, f"invalid YAML value: {err}") from None
    except (IndexError, KeyError) as err:  # an empty tagged scalar: !!int, !!bool (PyYAML)
        raise YamlError(
            source, f"invalid YAML value: a tagged scalar without a value ({err!r})"
        ) from None
    finally:
        loader.dispose()


def load(path: str | Path) -> Any:
    """The Python data of the YAML file ``path`` (see :func:`parse`)."""
    return parse(read_text(path), path)


# --------------------------------------------------------------------------------------------
# Dataclass schemas
# --------------------------------------------------------------------------------------------


def _is_number(value: Any) -> bool:
    """A YAML number, or a string Python reads as one (YAML 1.1 reads ``1e7`` as a string;
    ``yaml_load_typed`` converts it, as it is)."""
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return False
        return True
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_value(value: Any, hint: Any, field: str, source: str) -> None:
    """``value`` (parsed YAML) fits the type ``hint`` at the dotted ``field``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            _check_value(value, options[0], field, source)
        return
    if dataclasses.is_dataclass(hint):
        check_schema(value, hint, source, field)
        return

    def bad(expected: str):
        raise YamlError(source, f"{field} = {value!r}: expected {expected}", key=field, value=value)

    if hint is float and not _is_number(value):
        bad("a number")
    if hint is int and (isinstance(value, bool) or not isinstance(value, int)):
        bad("an integer")
    if hint is bool and not isinstance(value, bool):
        bad("true or false")
    if hint is str and not isinstance(value, str):
        bad("a string")
    if origin in (list, tuple) and args:
        if not isinstance(value, list):
            bad("a list")
        for i, item in enumerate(value):
            _check_value(item, args[0], f"{field}.{i}", source)
    if origin is dict and len(args) == 2:
        if not isinstance(value, dict):
            bad("a mapping")
        for key, item in value.items():
            if args[0] is str and not isinstance(key, str):
                raise YamlError(source, f"{field}: key {key!r} must be a name", key=field)
            _check_value(item, args[1], f"{field}.{key}", source)


def check_schema(data: Any, schema: type, source: str | Path, field: str = "") -> None:
    """``data`` (parsed YAML) is a mapping of the fields of the dataclass ``schema``: no unknown
    key, each value of its field's type (nested dataclasses, lists and mappings included).

    Raises :class:`YamlError` naming the dotted field and the value."""
    source = str(source)
    names = [f.name for f in dataclasses.fields(schema)]
    if not isinstance(data, dict):
        what = f"{field} = {data!r}" if field else f"the document is a {type(data).__name__}"
        if data is None and not field:
            what = "the file is empty"
        raise YamlError(
            source, f"{what}: expected a mapping of fields {names}", key=field or None, value=data
        )
    try:
        hints = typing.get_type_hints(schema)
    except (NameError, TypeError):  # unresolvable annotations: keys are still checked
        hints = {}
    for key, value in data.items():
        dotted = f"{field}.{key}" if field else str(key)
        if key not in names:
            raise YamlError(
                source, f"unknown key {dotted!r}; known: {names}", key=dotted, value=value
            )
        if key in hints:
            _check_value(value, hints[key], dotted, source)


def load_typed(
    schema: type,
    path: str | Path | None = None,
    *,
    text: str | None = None,
    source: str | Path | None = None,
    defaults: Any = None,
) -> Any:
    """An instance of the dataclass ``schema`` from the YAML file ``path`` (or ``text``).

    The document is parsed with :func:`parse` (duplicated keys, syntax) and checked with
    :func:`check_schema`, then loaded by ``pydrake.common.yaml.yaml_load_typed`` onto
    ``defaults`` (fields the file leaves out keep their default values)."""
    from pydrake.common.yaml import yaml_load_typed

    if text is None:
        if path is None:
            raise TypeError("load_typed needs a path or a text")
        text = read_text(path)
    source = str(source if source is not None else path if path is not None else "<string>")
    check_schema(parse(text, source), schema, source)
    kwargs = {} if defaults is None else {"defaults": defaults}
    return yaml_load_typed(schema=schema, data=text, **kwargs)
