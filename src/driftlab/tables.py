"""A small column-named table: written as CSV (machine-readable) and Markdown (readable)."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def format_value(value: Any, digits: int = 6) -> str:
    """Text of one cell: floats with ``digits`` significant digits, NaN as ``nan``."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.{digits}g}"
    return str(value)


@dataclass
class Table:
    """Rows of values under named columns, in insertion order."""

    columns: Sequence[str]
    rows: list[tuple[Any, ...]] = field(default_factory=list)

    def add(self, **values: Any) -> None:
        """Append a row given as ``column=value`` (every column, no others)."""
        if set(values) != set(self.columns):
            missing, extra = set(self.columns) - set(values), set(values) - set(self.columns)
            raise ValueError(f"row does not match columns: missing {sorted(missing)}, extra {sorted(extra)}")
        self.rows.append(tuple(values[c] for c in self.columns))

    def column(self, name: str) -> list[Any]:
        """All values of one column."""
        i = list(self.columns).index(name)
        return [row[i] for row in self.rows]

    def where(self, **match: Any) -> Table:
        """The rows whose columns equal the given values."""
        idx = [list(self.columns).index(k) for k in match]
        rows = [r for r in self.rows if all(r[i] == v for i, v in zip(idx, match.values()))]
        return Table(self.columns, rows)

    def to_csv(self) -> str:
        """CSV text with a header row; floats to 6 significant digits (byte-stable)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        writer.writerows([format_value(v) for v in row] for row in self.rows)
        return buf.getvalue()

    def to_markdown(self, columns: Sequence[str] | None = None,
                    headers: Sequence[str] | None = None,
                    formats: dict[str, Callable[[Any], str]] | None = None) -> str:
        """A Markdown table of ``columns`` (default all) with optional headers and formatters."""
        columns = list(columns or self.columns)
        headers = list(headers or columns)
        formats = formats or {}
        idx = [list(self.columns).index(c) for c in columns]
        lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
        for row in self.rows:
            cells = [formats.get(c, lambda v: format_value(v, 3))(row[i]) for c, i in zip(columns, idx)]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)
