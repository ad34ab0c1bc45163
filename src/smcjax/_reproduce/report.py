"""The reproduction report: sections of text, tables and figures, as markdown and JSON.

Every number the report prints sits in a :class:`Table` or a section's ``data``, and both go
to ``results.json`` unrounded, so the markdown is a rendering of the JSON.
"""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from .._spec.files import write_text
from ..plot import format_cell

RESULTS_SCHEMA = "smcjax.reproduction/1"


@dataclasses.dataclass
class Table:
    """A table: a header and rows of cells (numbers, strings, bools or None for "not given").

    ``thesis_rows`` marks the rows that hold the thesis's printed values, so a reader of
    ``results.json`` can find the published number beside smcjax's.
    """

    title: str
    columns: list
    rows: list
    notes: list = dataclasses.field(default_factory=list)
    thesis_rows: list = dataclasses.field(default_factory=list)

    def add(self, *cells, thesis: bool = False) -> None:
        if len(cells) != len(self.columns):
            raise ValueError(f"{self.title}: {len(cells)} cells for {len(self.columns)} columns")
        if thesis:
            self.thesis_rows.append(len(self.rows))
        self.rows.append(list(cells))

    def to_markdown(self) -> str:
        lines = [f"**{self.title}**", ""]
        lines.append("| " + " | ".join(_escape(c) for c in self.columns) + " |")
        lines.append("|" + "---|" * len(self.columns))
        for row in self.rows:
            lines.append("| " + " | ".join(_escape(format_cell(v)) for v in row) + " |")
        if self.notes:
            lines.append("")
            lines.extend(self.notes)
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {
            "title": self.title,
            "columns": list(self.columns),
            "rows": [[json_value(v) for v in row] for row in self.rows],
            "thesis_rows": list(self.thesis_rows),
            "notes": list(self.notes),
        }


def _escape(text: str) -> str:
    """A markdown table cell: a literal | would end the cell."""
    return str(text).replace("|", "\\|")


@dataclasses.dataclass
class Figure:
    """A PNG under ``figures/`` with its caption."""

    file: str
    caption: str

    def to_markdown(self) -> str:
        return f"![{self.caption}](figures/{self.file})\n\n*{self.caption}*"


@dataclasses.dataclass
class Section:
    """One case of the reproduction: markdown paragraphs, tables and figures, in order."""

    key: str
    title: str
    blocks: list = dataclasses.field(default_factory=list)
    data: dict = dataclasses.field(default_factory=dict)

    def text(self, *paragraphs: str) -> None:
        self.blocks.extend(paragraphs)

    def table(self, table: Table) -> Table:
        self.blocks.append(table)
        return table

    def figure(self, file: str, caption: str) -> None:
        self.blocks.append(Figure(file, caption))

    def to_markdown(self) -> str:
        parts = [f"## {self.title}"]
        for block in self.blocks:
            parts.append(block if isinstance(block, str) else block.to_markdown())
        return "\n\n".join(parts)

    def to_json(self) -> dict:
        return {
            "title": self.title,
            "tables": [b.to_json() for b in self.blocks if isinstance(b, Table)],
            "figures": [b.file for b in self.blocks if isinstance(b, Figure)],
            "data": json_value(self.data),
        }


def json_value(value):
    """JSON-safe copy: NumPy scalars and arrays to Python, NaN and infinities to None."""
    if isinstance(value, dict):
        return {str(k): json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_value(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_value(v) for v in value.tolist()]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def write_report(out: Path, header: list, sections: list, results: dict) -> None:
    """Write ``out/report.md`` and ``out/results.json``."""
    contents = [f"{i}. [{s.title}](#{anchor(s.title)})" for i, s in enumerate(sections, 1)]
    markdown = "\n\n".join(
        [*header, "## Contents\n\n" + "\n".join(contents), *(s.to_markdown() for s in sections)]
    )
    write_text(out / "report.md", markdown + "\n")
    results = {**results, "cases": {s.key: s.to_json() for s in sections}}
    write_text(out / "results.json", json.dumps(json_value(results), indent=1) + "\n")


def anchor(title: str) -> str:
    """The GitHub-style anchor of a markdown heading."""
    kept = "".join(c for c in title.lower() if c.isalnum() or c in " -_")
    return kept.replace(" ", "-")
