"""The paper's LaTeX (its captions and claims, copied into ``study/reports/paper_data/``) as plain text."""

from __future__ import annotations

import re

_LATEX = (
    (re.compile(r"(?:the )?\\Appendix~\\ref\{[^}]*\}"), "the appendix"),
    (re.compile(r"~?\\cite\{[^}]*\}"), ""),
    (re.compile(r"\\text(?:it|bf|tt)\{([^}]*)\}"), r"\1"),
    (re.compile(r"\$([^$]*)\$"), lambda m: m.group(1).replace(r"\times", "×").replace(" ", "")),
    (re.compile(r"~"), " "),
)


def plain_text(latex: str) -> str:
    """A caption's LaTeX as text: emphasis dropped, citations removed, ``$5 \\times 10^5$`` as ``5×10^5``."""
    for pattern, repl in _LATEX:
        latex = pattern.sub(repl, latex)
    return latex
