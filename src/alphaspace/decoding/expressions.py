"""The reasoning's arithmetic: the value of a line's expression, and the value a line still owes."""

from __future__ import annotations

import functools
import re

_EXPRESSION_TOKEN = re.compile(r"\s*(?:(\d+)|(max|min)|([a-z]+)|([-+(),]))")


def evaluate(text: str) -> int | None:
    """The value of a reasoning line's expression (whole numbers, ``+``, ``-``, ``max(...)``,
    ``min(...)``, parentheses; lower-case words such as ``top`` are labels and are skipped), or None
    when ``text`` is not one."""
    parts: list[str] = []
    position = 0
    text = text.rstrip()
    while position < len(text):
        match = _EXPRESSION_TOKEN.match(text, position)
        if match is None:
            return None
        position = match.end()
        if match[3] is None:
            parts.append(match[0].strip())
    if not any(part.isdigit() for part in parts):
        return None
    at = 0

    def peek() -> str:
        return parts[at] if at < len(parts) else ""

    def term() -> int | None:
        nonlocal at
        part = peek()
        at += 1
        if part.isdigit():
            return int(part)
        if part in ("max", "min") and peek() == "(":
            at += 1
            values = [expression()]
            while peek() == ",":
                at += 1
                values.append(expression())
            if peek() != ")" or None in values:
                return None
            at += 1
            return (max if part == "max" else min)(values)  # type: ignore[type-var]
        if part == "(":
            value = expression()
            if peek() != ")":
                return None
            at += 1
            return value
        if part == "-":
            value = term()
            return None if value is None else -value
        return None

    def expression() -> int | None:
        nonlocal at
        value = term()
        while value is not None and peek() in ("+", "-"):
            sign = 1 if peek() == "+" else -1
            at += 1
            right = term()
            value = None if right is None else value + sign * right
        return value

    try:
        value = expression()
    except RecursionError:
        return None
    return value if at == len(parts) else None


@functools.lru_cache(maxsize=4096)  # asked for every token of every answer; the lines repeat
def pending_value(line: str) -> str | None:
    """What the reasoning line ``line`` must go on with: the rest of its value once it reads
    ``... = expression = `` (``""``: the value is complete, so no further digit), else None."""
    last = line.rfind("=")
    previous = line.rfind("=", 0, last) if last > 0 else -1
    if previous < 0:
        return None
    value = evaluate(line[previous + 1 : last])
    if value is None:
        return None
    wanted, written = f" {value}", line[last + 1 :]
    return wanted[len(written) :] if wanted.startswith(written) else None


def line_value(line: str) -> int | None:
    """The value a finished reasoning line computed (``... = expression = value``), else None."""
    if pending_value(line) != "":
        return None
    return int(line[line.rfind("=") + 1 :])
