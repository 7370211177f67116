"""Regenerate docs/reliability.md's measured table from a fault report.

    .venv/bin/python -m pytest -s tests/test_faults.py --fault-report runs/fault_report.json
    .venv/bin/python -m tests.reliability_doc runs/fault_report.json

The table sits between two markers in the doc; everything else there is written by hand.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tests.faultlab import table

DOC = Path(__file__).resolve().parent.parent / "docs" / "reliability.md"
BEGIN, END = "<!-- fault table: begin -->", "<!-- fault table: end -->"


def render(rows: list[dict], doc: str) -> str:
    head, sep, rest = doc.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise SystemExit(f"{DOC}: no {BEGIN} ... {END} markers")
    return f"{head}{BEGIN}\n{table(rows)}\n{END}{tail}"


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    rows = json.loads(Path(argv[0]).read_text())
    DOC.write_text(render(rows, DOC.read_text()))
    print(f"wrote {len(rows)} rows to {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
