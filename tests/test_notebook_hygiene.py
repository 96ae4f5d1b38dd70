"""Committed notebooks speak to their readers, not about the computer that ran them."""
import json
import os
import re
import site
import sys
import tempfile
from pathlib import Path

import pytest

from notebook_outputs import stored_outputs_problem

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
MACHINE = re.compile(r"this (offline )?machine|on this computer", re.I)
TQDM = re.compile(r"\d+%\|[^|]*\| *\d+/\d+|it/s\]|IProgress not found")


def absolute_paths() -> list[str]:
    """Folders whose absolute paths must not appear: home, temp, the interpreter's and the clone's."""
    places = {str(Path.home()), tempfile.gettempdir(), "/tmp/", sys.prefix, sys.base_prefix,
              str(Path(__file__).resolve().parents[1])}
    places |= set(site.getsitepackages()) | {site.getusersitepackages()}
    return sorted(p for p in places if p and len(p) > 4)


def outputs(nb: dict):
    for k, cell in enumerate(nb["cells"]):
        for out in cell.get("outputs", []):
            text = "".join(out.get("text", "")) if "text" in out else json.dumps(out.get("data", {}).get("text/plain", ""))
            yield k, out.get("name", out.get("output_type")), text


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_stored_outputs_hold_no_machine_paths_no_progress_noise_and_no_timestamps(path):
    nb = json.loads(path.read_text())
    places = absolute_paths()
    for k, stream, text in outputs(nb):
        for place in places:
            assert place not in text, f"cell {k}: output shows the path {place}"
        assert not TQDM.search(text), f"cell {k}: a progress bar's text is stored"
        assert stream != "stderr" or not text.strip(), f"cell {k}: stderr output is stored: {text[:200]}"
    for k, cell in enumerate(nb["cells"]):
        assert "execution" not in cell.get("metadata", {}), f"cell {k}: execution timestamps are stored"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_machine_wording_and_a_summary_with_exercises(path):
    nb = json.loads(path.read_text())
    text = "\n".join("".join(c["source"]) for c in nb["cells"])
    assert not MACHINE.search(text), MACHINE.search(text).group(0)
    md = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    assert "## Summary" in md and "## Exercises" in md
    first = next(c for c in nb["cells"] if c["cell_type"] == "code")
    assert "setup_notebook(seed=" in "".join(first["source"])


def test_the_product_text_names_no_one_machine():
    root = Path(__file__).resolve().parents[1]
    pages = [root / "README.md", root / "datasets" / "README.md", *root.joinpath("docs", "site").glob("*.md")]
    for f in [*pages, *root.joinpath("e2e_course").rglob("*.py")]:
        m = MACHINE.search(f.read_text())
        assert m is None, f"{f.relative_to(root)}: '{m.group(0)}'"
    for f in pages:
        assert os.path.sep + "work" + os.path.sep not in f.read_text(), f.relative_to(root)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_the_stored_outputs_are_the_laptop_run_and_the_header_says_so(path):
    assert stored_outputs_problem(path) is None, stored_outputs_problem(path)
    nb = json.loads(path.read_text())
    title = "".join(nb["cells"][0]["source"])
    assert re.search(r"Outputs below: the `laptop` preset, executed in \d+ (s|min) on a \d+-core ", title), title[-300:]
