"""Render built tables as Markdown, LaTeX (booktabs) or long-form CSV.

Numbers of several seeds print as ``mean ± std``; an :class:`~prediflow.report.cells.Omitted`
table becomes one line (Markdown, LaTeX) or nothing (CSV).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence

from prediflow.report.cells import Cell, Column, Item, Omitted, Row
from prediflow.report.runs import Stat


def _fmt(stat: Stat | None, fmt: str, percent: bool, bold: bool, tex: bool) -> str:
    if stat is None:
        return "--" if tex else "–"
    text = format(stat.mean, fmt)
    if percent:
        text += r"\%" if tex else "%"
    if stat.n > 1:
        text += (r"$\pm$" if tex else " ± ") + format(stat.std, fmt)
    if bold:
        text = rf"\textbf{{{text}}}" if tex else f"**{text}**"
    return text


def _cell_text(cell: Cell, col: Column, tex: bool) -> str:
    if cell.text is not None:
        return _tex_escape(cell.text) if tex else cell.text
    bold = cell.bold or (False,) * len(cell.values)
    return " / ".join(
        _fmt(v, col.fmt, cell.percent, b, tex) for v, b in zip(cell.values, bold, strict=True)
    )


def _label(row: Row) -> str:
    return f"{row.label} ({row.n_seeds} seeds)" if row.n_seeds > 1 else row.label


def _tex_escape(text: str) -> str:
    for a, b in (
        ("\\", r"\textbackslash{}"),
        ("&", r"\&"),
        ("%", r"\%"),
        ("_", r"\_"),
        ("#", r"\#"),
        ("$", r"\$"),
        ("{", r"\{"),
        ("}", r"\}"),
        ("±", r"$\pm$"),
    ):
        text = text.replace(a, b)
    return text


def to_markdown(items: Sequence[Item]) -> str:
    """Render tables as GitHub Markdown (pipe tables; omitted tables as one italic line)."""
    out = []
    for item in items:
        if isinstance(item, Omitted):
            out.append(f"_{item.title}: omitted ({item.reason})._\n")
            continue
        lines = [f"### {item.title}", ""]
        lines.append("| Model | " + " | ".join(c.header for c in item.columns) + " |")
        lines.append("|---|" + "---|" * len(item.columns))
        for r in item.rows:
            cells = [
                _cell_text(c, col, tex=False) for c, col in zip(r.cells, item.columns, strict=True)
            ]
            lines.append(f"| {_label(r)} | " + " | ".join(cells) + " |")
        if item.note:
            lines += ["", item.note]
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def to_latex(items: Sequence[Item]) -> str:
    """Render tables as booktabs LaTeX ``table*`` floats with ``B / M / W`` cells."""
    out = []
    for item in items:
        if isinstance(item, Omitted):
            out.append(f"% {_tex_escape(item.title)}: omitted ({_tex_escape(item.reason)}).\n")
            continue
        n = len(item.columns) + 1
        lines = [
            r"\begin{table*}[htbp]",
            rf"\caption{{{_tex_escape(item.title)}}}",
            r"\centering",
            rf"\begin{{tabular}}{{{'c' * n}}}",
            r"\toprule",
            "Model & " + " & ".join(_tex_escape(c.header) for c in item.columns) + r" \\ \midrule",
        ]
        for i, r in enumerate(item.rows):
            if r.section and i > 0:
                lines.append(r"\midrule")
            cells = [
                _cell_text(c, col, tex=True) for c, col in zip(r.cells, item.columns, strict=True)
            ]
            lines.append(f"{_tex_escape(_label(r))} & " + " & ".join(cells) + r" \\")
        lines += [r"\bottomrule", r"\end{tabular}"]
        if item.note:
            lines.append(rf"\par\footnotesize {_tex_escape(item.note)}")
        lines.append(r"\end{table*}")
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def to_csv(items: Sequence[Item]) -> str:
    """Render tables in long form: ``table,model,column,part,mean,std,n_seeds`` rows."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["table", "model", "column", "part", "mean", "std", "n_seeds"])
    for item in items:
        if isinstance(item, Omitted):
            continue
        for r in item.rows:
            for cell, col in zip(r.cells, item.columns, strict=True):
                if cell.text is not None:
                    writer.writerow([item.key, r.label, col.header, "text", cell.text, "", ""])
                    continue
                for part, v in zip(col.parts, cell.values, strict=True):
                    if v is not None:
                        writer.writerow(
                            [item.key, r.label, col.header, part, repr(v.mean), repr(v.std), v.n]
                        )
    return buf.getvalue()
