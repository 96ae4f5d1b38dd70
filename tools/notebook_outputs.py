"""The rule for the notebooks' stored outputs: the laptop run, fully executed (one home for the site build
and the hygiene test; ``tools/execute_notebooks.py`` writes such outputs)."""
from __future__ import annotations

import json
import re
from pathlib import Path

SITE_PRESET = "laptop"
PRINTED_PRESET = re.compile(r"^preset: (\w+) ", re.M)     # setup_notebook's line, e.g. "preset: laptop (set ..."


def stored_outputs_problem(path: Path) -> str | None:
    """Why the notebook's stored outputs are not the laptop run, fully executed; None when they are."""
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    if not any(c.get("outputs") for c in code):
        return "has no stored outputs"
    printed = "".join("".join(o.get("text", "")) for o in code[0].get("outputs", []))
    found = PRINTED_PRESET.search(printed)
    if found is None or found.group(1) != SITE_PRESET:
        shown = f"the `{found.group(1)}` preset's" if found else "no preset line in its first cell's"
        return f"stores {shown} outputs, not the `{SITE_PRESET}` run"
    if not all(c.get("execution_count") or not c.get("outputs") for c in code):
        return "stores outputs of cells that were not executed in order (no execution count)"
    return None
