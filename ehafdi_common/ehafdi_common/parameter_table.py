"""A node's parameters declared once: name, type, range or choices, default, unit and meaning.

Pure (no rclpy), so a core, an offline tool and the docs read the same table as the node. The
node declares from it (ehafdi_common.parameters.declare_table, whose descriptors are what
`ros2 param describe` shows), checks requested changes with `check`, and the docs' parameter
tables are rendered from it (`render`; `python -m ehafdi_tools.parameter_docs DOC` rewrites the
tables of DOC in place, and tests/node/test_parameter_tables.py checks that they agree).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping

_BEGIN = "<!-- parameters of {node}: rendered from its table by `python -m ehafdi_tools.parameter_docs` -->"
_END = "<!-- end of the parameters of {node} -->"


class ParameterValueError(ValueError):
    """A parameter value of the wrong type or outside its range; str() says which and why."""


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its default fixes the type (bool, int, float, str or a list of str)."""

    default: object
    low: float | None = None
    high: float | None = None
    unit: str = ""
    description: str = ""
    read_only: bool = False
    choices: tuple = ()
    pattern: str = ""          # a string must match this regular expression whole


    @property
    def kind(self) -> type:
        return type(self.default)

    def check(self, name: str, value):
        """The value as the parameter's type, or ParameterValueError. An integer is accepted
        where a float is asked; a bool is not a number."""
        if self.choices:
            if value not in self.choices:
                raise ParameterValueError(f"{name} must be one of {', '.join(map(str, self.choices))}, got {value!r}")
            return value
        kind = self.kind
        if kind in (list, tuple) and self.default and isinstance(self.default[0], float):
            return self._check_numbers(name, value)
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterValueError(f"{name} must be true or false, got {value!r}")
            return value
        if kind in (int, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterValueError(f"{name} must be a number, got {value!r}")
            if kind is int:
                if isinstance(value, float) and not (math.isfinite(value) and value == int(value)):
                    raise ParameterValueError(f"{name} must be a whole number, got {value!r}")
                value = int(value)
            else:
                value = float(value)
                if not math.isfinite(value):
                    raise ParameterValueError(f"{name} must be finite, got {value!r}")
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                raise ParameterValueError(f"{name} must be in [{_number(self.low)}, {_number(self.high)}]"
                                          f"{' ' + self.unit if self.unit else ''}, got {value!r}")
            return value
        if not isinstance(value, kind):
            raise ParameterValueError(f"{name} must be a {kind.__name__}, got {value!r}")
        if self.pattern and not re.fullmatch(self.pattern, value):
            raise ParameterValueError(f"{name} must match {self.pattern}, got {value!r}")
        return value

    def _check_numbers(self, name: str, value) -> list:
        """A float array of the default's length (integers accepted), each within the range."""
        try:
            numbers = [v for v in value]
        except TypeError:
            numbers = None
        if numbers is None or len(numbers) != len(self.default) or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) for v in numbers):
            raise ParameterValueError(f"{name} must be {len(self.default)} numbers, got {value!r}")
        numbers = [float(v) for v in numbers]
        if not all(math.isfinite(v) and (self.low is None or v >= self.low) and (self.high is None or v <= self.high)
                   for v in numbers):
            raise ParameterValueError(f"{name} must be {len(self.default)} numbers in [{_number(self.low)}, "
                                      f"{_number(self.high)}]{' ' + self.unit if self.unit else ''}, got {value!r}")
        return numbers

    def text(self) -> str:
        """The description with its unit and choices, as `ros2 param describe` shows it."""
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        return f"{text}; one of {', '.join(map(str, self.choices))}" if self.choices else text


def _number(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e7:
        return f"{value:,.0f}" if abs(value) >= 10_000 else f"{value:g}"
    return f"{value:g}"


def _range(spec: ParameterSpec) -> str:
    if spec.choices:
        return ", ".join(map(str, spec.choices))
    if spec.kind is bool or (spec.low is None and spec.high is None):
        return "-"
    return f"{_number(spec.low)} to {_number(spec.high)}"


def _default(spec: ParameterSpec) -> str:
    if isinstance(spec.default, bool):
        return str(spec.default).lower()
    if isinstance(spec.default, str):
        return f'"{spec.default}"'
    if isinstance(spec.default, (list, tuple)):
        return "[" + ", ".join(_number(v) if isinstance(v, float) else f'"{v}"' for v in spec.default) + "]"
    return _number(spec.default)


def markdown_table(table: Mapping[str, ParameterSpec]) -> str:
    """The docs' table of one node's parameters, one row each, in the table's order."""
    rows = ["| name | default | range | unit | change | what |", "|---|---|---|---|---|---|"]
    for name, spec in table.items():
        what = spec.description.replace("|", "\\|")
        rows.append(f"| `{name}` | {_default(spec)} | {_range(spec)} | {spec.unit or '-'} | "
                    f"{'start-up' if spec.read_only else 'live'} | {what} |")
    return "\n".join(rows)


def render(text: str, tables: Mapping[str, Mapping[str, ParameterSpec]]) -> str:
    """text with every marked node table replaced by the one rendered from its table."""
    for node, table in tables.items():
        pattern = re.compile(re.escape(_BEGIN.format(node=node)) + r"\n.*?\n" + re.escape(_END.format(node=node)),
                             re.S)
        block = f"{_BEGIN.format(node=node)}\n{markdown_table(table)}\n{_END.format(node=node)}"
        text = pattern.sub(lambda _: block, text)
    return text


def marked_nodes(text: str) -> list[str]:
    return re.findall(r"<!-- parameters of (\w+): rendered", text)
