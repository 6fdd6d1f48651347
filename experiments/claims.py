"""The README's experiment table carries what each experiment's committed results found.

The third column of the README table "Experiments and what their plots show"
is not written by hand: each cell is the experiment's ``findings()``
sentence, formatted from ``reports/<name>/results.json`` (and, for measured
times, ``timings.json``) by :func:`experiments.runner.findings_of`, the same
sentence the report index shows. After regenerating the report, rewrite the
column with::

    python -m experiments.claims --write

``python -m experiments.claims`` (no flag) only checks, and exits 1 naming
each row that disagrees with the committed results; a test runs the check.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .runner import describe_all, findings_of

__all__ = ["readme_findings", "expected_findings", "rewrite_readme", "main"]

ROOT = Path(__file__).resolve().parents[1]
HEADER = "| experiment | what its plots show | what the quick report found |"


def _table_rows(lines: list[str]) -> list[int]:
    """Line numbers of the experiment table's body rows."""
    start = lines.index(HEADER) + 2  # skip the header and its | --- | rule
    end = start
    while end < len(lines) and lines[end].startswith("| `"):
        end += 1
    return list(range(start, end))


def _split(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split(" | ")]


def readme_findings(text: str) -> dict[str, str]:
    """``{experiment name: its "what the quick report found" cell}`` from the README's text."""
    lines = text.splitlines()
    cells = [_split(lines[i]) for i in _table_rows(lines)]
    return {c[0].strip("`"): c[2] for c in cells}


def expected_findings(reports: Path) -> dict[str, str]:
    """``{experiment name: findings sentence}`` from the committed report folders under ``reports``."""
    return {name: findings_of(Path(reports) / name) for name, _ in describe_all()}


def rewrite_readme(text: str, expected: dict[str, str]) -> str:
    """The README's text with the table's third column replaced by ``expected``.

    Raises
    ------
    ValueError
        When the table's experiments are not exactly the registered ones.
    """
    lines = text.splitlines(keepends=True)
    rows = _table_rows([ln.rstrip("\n") for ln in lines])
    names = [_split(lines[i])[0].strip("`") for i in rows]
    if names != list(expected):
        raise ValueError(f"README experiment table lists {names}; the registered experiments are {list(expected)}")
    for i in rows:
        name, plots, _ = _split(lines[i])
        lines[i] = f"| {name} | {plots} | {expected[name.strip('`')]} |\n"
    return "".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.claims", description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="rewrite the README column from the committed results")
    parser.add_argument("--readme", type=Path, default=ROOT / "README.md")
    parser.add_argument("--reports", type=Path, default=ROOT / "reports")
    args = parser.parse_args(argv)
    text = args.readme.read_text(encoding="utf-8")
    expected = expected_findings(args.reports)
    if args.write:
        args.readme.write_text(rewrite_readme(text, expected), encoding="utf-8")
        return 0
    found = readme_findings(text)
    wrong = [n for n in expected if found.get(n) != expected[n]]
    for n in wrong:
        print(f"{args.readme}: experiment table row '{n}' says {found.get(n)!r}; "
              f"{args.reports / n / 'results.json'} gives {expected[n]!r}", file=sys.stderr)
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())
