"""How the report writes a table's values: CSV number format, Markdown and LaTeX tables."""

from __future__ import annotations

import numpy as np
import pandas as pd

FLOAT_FORMAT = "%.6g"


def fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if np.isnan(v) else FLOAT_FORMAT % v
    return "" if v is None else str(v)


def to_markdown(df: pd.DataFrame, bold: pd.DataFrame | None = None) -> str:
    cells = [[fmt(v) for v in row] for row in df.itertuples(index=False)]
    if bold is not None:
        cells = [[f"**{c}**" if bold.iat[i, j] and c else c for j, c in enumerate(r)] for i, r in enumerate(cells)]
    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "|".join("---" for _ in df.columns) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in cells]) + "\n"


def _tex(s: str) -> str:
    s = str(s)
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#")):
        s = s.replace(a, b)
    return s.replace("±", r"$\pm$")


def to_latex(df: pd.DataFrame, label: str, caption: str, bold: pd.DataFrame | None = None) -> str:
    cells = [[_tex(fmt(v)) for v in row] for row in df.itertuples(index=False)]
    if bold is not None:
        cells = [[rf"\textbf{{{c}}}" if bold.iat[i, j] and c else c for j, c in enumerate(r)]
                 for i, r in enumerate(cells)]
    body = [r"\begin{table}[htbp]", r"\centering", rf"\caption{{{_tex(caption)}}}", rf"\label{{{label}}}",
            r"\begin{tabular}{l" + "c" * (len(df.columns) - 1) + "}", r"\toprule",
            " & ".join(_tex(c) for c in df.columns) + r" \\", r"\midrule"]
    body += [" & ".join(r) + r" \\" for r in cells]
    body += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(body) + "\n"
