"""Strict JSON extraction from model replies, and a small schema checker.

A reply is accepted in exactly two forms:

1. the whole reply (after stripping white space) is one JSON value; or
2. the reply contains exactly one fenced block opened by three backticks and the word
   ``json`` (any case), whose body is one JSON value. Text before and after the fence (the
   model's reasoning) is ignored.

Anything else (no JSON, two JSON fences, a fence that does not parse, a value of the wrong
shape) raises :class:`MalformedReplyError` with a snippet of the reply. Nothing is repaired or
guessed: no trailing-comma fixing, no quote swapping, no "first thing between braces".

The schema language is a small subset of JSON Schema, written as plain dicts:

==================  ===========================================================================
key                 meaning
==================  ===========================================================================
``type``            ``"object"``, ``"array"``, ``"string"``, ``"boolean"``, ``"number"``,
                    ``"integer"``, ``"null"``, or a tuple/list of them (booleans are never
                    numbers)
``properties``      object: ``{key: schema}`` of known keys
``required``        object: keys that must be present
``additional``      object: schema every key not in ``properties`` must match; ``False``
                    forbids other keys; absent means any value is allowed
``items``           array: schema of every item
``min_items``       array: least number of items
``max_items``       array: largest number of items
``unique``          array: items (compared as JSON text) must be distinct
``enum``            any: the allowed values
``min_length``      string: least length (``1`` forbids empty strings)
==================  ===========================================================================
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping
from typing import Any

from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "MalformedReplyError",
    "Schema",
    "VLMError",
    "extract_json",
    "parse_reply",
    "snippet",
    "validate",
]

Schema = Mapping[str, Any]

_SNIPPET_CHARS = 240
# A fence: three backticks, optional language word, newline (or spaces), body, three backticks.
_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[ \t]*\r?\n?(.*?)```", re.DOTALL)
_TYPES: dict[str, tuple[type, ...]] = {
    "object": (dict,),
    "array": (list,),
    "string": (str,),
    "boolean": (bool,),
    "number": (int, float),
    "integer": (int,),
    "null": (type(None),),
}


class VLMError(ReasonerError, RuntimeError):
    """Base class of the errors of the VLM client and of everything built on it."""


class MalformedReplyError(VLMError, ValueError):
    """A model reply holds no valid JSON of the expected shape.

    Attributes:
        text: The full reply text.
        problem: What was wrong, without the snippet.
    """

    def __init__(self, problem: str, text: str = "") -> None:
        self.problem = problem
        self.text = text
        super().__init__(f"malformed model reply: {problem}. Reply starts: {snippet(text)!r}. "
                         "The reply must be pure JSON or contain exactly one ```json fenced "
                         "block matching the requested format; it is never repaired")


def snippet(text: str, limit: int = _SNIPPET_CHARS) -> str:
    """The first ``limit`` characters of ``text`` (white space collapsed), for messages."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[:limit - 3] + "..."


def extract_json(text: str) -> Any:
    """The one JSON value of a reply (see the module docstring for the accepted forms).

    Args:
        text: The reply's text content.

    Returns:
        The parsed value (dict, list, str, number, bool or None).

    Raises:
        MalformedReplyError: The reply is empty, has no JSON, has more than one ```json block,
            or its JSON does not parse.
    """
    if not isinstance(text, str):
        raise MalformedReplyError(f"the reply content is a {type(text).__name__}, not text",
                                  repr(text))
    stripped = text.strip()
    if not stripped:
        raise MalformedReplyError("the reply is empty", text)
    try:
        return json.loads(stripped)
    except json.JSONDecodeError:
        pass  # not pure JSON: only a fence may carry it
    blocks = [body for lang, body in _FENCE.findall(text) if lang.lower() == "json"]
    if not blocks:
        raise MalformedReplyError("no ```json fenced block and the reply is not pure JSON", text)
    if len(blocks) > 1:
        raise MalformedReplyError(f"{len(blocks)} ```json blocks; exactly one is allowed", text)
    try:
        return json.loads(blocks[0])
    except json.JSONDecodeError as exc:
        raise MalformedReplyError(f"the ```json block does not parse ({exc.msg} at line "
                                  f"{exc.lineno} column {exc.colno})", text) from None


def _type_name(value: Any) -> str:
    for name, types in _TYPES.items():
        if isinstance(value, bool) and name != "boolean":
            continue
        if isinstance(value, types):
            return name
    return type(value).__name__


def _type_ok(value: Any, expected: str) -> bool:
    if expected not in _TYPES:
        raise ValueError(f"schema uses unknown type {expected!r}; valid: {', '.join(_TYPES)}")
    if isinstance(value, bool) and expected != "boolean":
        return False
    if expected == "number" and isinstance(value, float) and value != value:  # NaN
        return False
    return isinstance(value, _TYPES[expected])


def validate(value: Any, schema: Schema, path: str = "$") -> list[str]:
    """Every way ``value`` breaks ``schema``, as ``"<json path>: <problem>"`` strings.

    Args:
        value: A parsed JSON value.
        schema: A schema in the module's small language.
        path: Path of ``value`` in the document, for messages.

    Returns:
        The problems; empty when the value conforms.
    """
    problems: list[str] = []
    expected = schema.get("type")
    if expected is not None:
        options = [expected] if isinstance(expected, str) else list(expected)
        if not any(_type_ok(value, t) for t in options):
            return [f"{path}: expected {' or '.join(options)}, got {_type_name(value)}"]
    if "enum" in schema and value not in schema["enum"]:
        problems.append(f"{path}: {value!r} is not one of {list(schema['enum'])}")
    if isinstance(value, str) and len(value) < schema.get("min_length", 0):
        problems.append(f"{path}: string shorter than {schema['min_length']} characters")
    if isinstance(value, dict):
        props: Mapping[str, Schema] = schema.get("properties", {})
        for key in schema.get("required", ()):
            if key not in value:
                problems.append(f"{path}: missing required key {key!r}")
        additional = schema.get("additional")
        for key, item in value.items():
            if key in props:
                problems += validate(item, props[key], f"{path}.{key}")
            elif additional is False:
                problems.append(f"{path}: unexpected key {key!r} (allowed: {sorted(props)})")
            elif isinstance(additional, Mapping):
                problems += validate(item, additional, f"{path}.{key}")
    if isinstance(value, list):
        if len(value) < schema.get("min_items", 0):
            problems.append(f"{path}: {len(value)} items, at least {schema['min_items']} needed")
        if "max_items" in schema and len(value) > schema["max_items"]:
            problems.append(f"{path}: {len(value)} items, at most {schema['max_items']} allowed")
        if schema.get("unique"):
            seen = [json.dumps(v, sort_keys=True) for v in value]
            dupes = sorted({s for s in seen if seen.count(s) > 1})
            if dupes:
                problems.append(f"{path}: duplicate items {dupes}")
        if "items" in schema:
            for i, item in enumerate(value):
                problems += validate(item, schema["items"], f"{path}[{i}]")
    return problems


def parse_reply(
    text: str,
    schema: Schema | None = None,
    check: Callable[[Any], list[str]] | None = None,
) -> Any:
    """Extract a reply's JSON and check it against a schema and an optional extra check.

    Args:
        text: The reply's text content.
        schema: Shape the JSON must have (see the module docstring); None skips the check.
        check: Extra semantic check run after the schema passes; returns problem strings
            (e.g. "final feature 'x' is not among the candidates").

    Returns:
        The parsed JSON value.

    Raises:
        MalformedReplyError: Extraction failed or any problem was found (all are listed).
    """
    value = extract_json(text)
    problems = validate(value, schema) if schema is not None else []
    if not problems and check is not None:
        problems = list(check(value))
    if problems:
        shown = "; ".join(problems[:6]) + (f"; and {len(problems) - 6} more"
                                            if len(problems) > 6 else "")
        raise MalformedReplyError(f"the JSON does not match the requested format: {shown}", text)
    return value
