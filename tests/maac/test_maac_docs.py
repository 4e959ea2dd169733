"""docs/maac.md quotes the line of code behind each equation; the quotes must stay true."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_maac_docs_quote_real_lines():
    doc = (ROOT / "docs" / "maac.md").read_text()
    section = doc.split("## Equations → code", 1)[1].split("\n## ", 1)[0]
    source = "\n".join(p.read_text() for p in (ROOT / "maac_sb3" / "maac").glob("*.py"))
    rows = [r for r in section.splitlines() if r.startswith("| ") and not r.startswith("| what") and "---" not in r]
    assert len(rows) >= 15
    for row in rows:
        quoted = re.findall(r"`([^`]+)`", row.rsplit("|", 2)[-2])
        assert quoted, row
        assert quoted[-1] in source, f"docs/maac.md quotes a line that is not in maac_sb3/maac: {quoted[-1]}"
