"""The website's sources: what the README and the site name exists, and the build refuses notebooks that do not
hold the laptop run (tools/build_site.py; the browser checks are in test_site_browser.py)."""
import json
import re
import shutil
from pathlib import Path

import pytest

from build_site import check_notebooks, main
from notebook_outputs import stored_outputs_problem

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs" / "site").glob("*.md"))
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")                    # [text](target) and ![alt](target)
INCLUDE = re.compile(r"^```\{include\} (\S+)", re.M)
NAMED_PATH = re.compile(r"`((?:notebooks|docs|bench|tools|tests|datasets|e2e_course)/[\w/-]+\.(?:py|ipynb|md|png|gif|txt|toml|json))`")
TOCTREE = re.compile(r"^```\{toctree\}\n(.*?)^```", re.M | re.S)


def markdown_of(path: Path) -> str:
    if path.suffix == ".ipynb":
        cells = json.loads(path.read_text())["cells"]
        return "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    return path.read_text()


def missing_targets(path: Path) -> list[str]:
    """What a Markdown file or notebook links to, includes or lists in a toctree, and a Markdown file names as a
    repository file in code, that does not exist."""
    text = markdown_of(path)
    named = [t.split("#")[0] for t in LINK.findall(text) if not re.match(r"[a-z]+:", t) and not t.startswith("#")]
    named += INCLUDE.findall(text)
    for toctree in TOCTREE.findall(text):
        named += [ln.strip() for ln in toctree.splitlines() if ln.strip() and not ln.startswith(":")]
    missing = [t for t in named if not (path.parent / t).exists() and not list(path.parent.glob(t))
               and not (path.parent / f"{t}.md").exists()]
    named_files = NAMED_PATH.findall(text) if path.suffix == ".md" else []
    return missing + [p for p in named_files if not (ROOT / p).exists()]


@pytest.mark.parametrize("path", [ROOT / "README.md", ROOT / "datasets" / "README.md", *PAGES, *NOTEBOOKS],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_every_notebook_figure_and_page_named_exists(path):
    assert missing_targets(path) == []


def test_a_name_that_does_not_exist_is_found(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("![a](figures/gone.png) [b](other.md) [c](https://example.org) `notebooks/99_gone.ipynb`\n"
                    "```{toctree}\n:hidden:\nchapter\n```\n")
    (tmp_path / "other.md").write_text("# other\n")
    assert missing_targets(page) == ["figures/gone.png", "chapter", "notebooks/99_gone.ipynb"]


def test_the_start_page_lists_every_notebook_and_the_site_lists_every_page():
    readme = (ROOT / "README.md").read_text()
    for nb in NOTEBOOKS:
        assert f"](notebooks/{nb.name})" in readme, f"README's notebooks table does not link {nb.name}"
    index = (ROOT / "docs" / "site" / "index.md").read_text()
    for page in PAGES:
        assert page.name == "index.md" or re.search(rf"^{page.stem}$", index, re.M), f"{page.name} is in no toctree"
        assert page.name == "index.md" or f"(docs/site/{page.name})" in readme or page.stem == "dataset-format", \
            f"README does not point to {page.name}"


def course_with(tmp_path: Path, broken: str, edit) -> Path:
    """A course folder holding the real notebooks, one of them changed by ``edit``."""
    shutil.copytree(ROOT / "notebooks", tmp_path / "notebooks", ignore=shutil.ignore_patterns(".*"))
    nb_path = tmp_path / "notebooks" / broken
    nb = json.loads(nb_path.read_text())
    edit(nb)
    nb_path.write_text(json.dumps(nb))
    return tmp_path


def clear_outputs(nb):
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            cell["outputs"], cell["execution_count"] = [], None


def quick_outputs(nb):
    first = next(c for c in nb["cells"] if c["cell_type"] == "code")
    for out in first["outputs"]:
        if "text" in out:
            out["text"] = "".join(out["text"]).replace("preset: laptop ", "preset: quick ")


@pytest.mark.parametrize("edit, said", [(clear_outputs, "has no stored outputs"),
                                        (quick_outputs, "stores the `quick` preset's outputs, not the `laptop` run")])
def test_the_build_refuses_a_notebook_that_is_not_the_laptop_run_in_one_line(tmp_path, capsys, edit, said):
    root = course_with(tmp_path / "course", "04_closed_loop_inference.ipynb", edit)
    out = tmp_path / "site"
    assert main(["--root", str(root), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("build_site: error: notebooks/04_closed_loop_inference.ipynb "), err
    assert said in err
    assert not out.exists(), "the build wrote before refusing"


def test_the_rule_reads_the_preset_that_setup_notebook_printed(tmp_path):
    root = course_with(tmp_path, "00_overview.ipynb", lambda nb: None)
    assert check_notebooks(root) == sorted((root / "notebooks").glob("*.ipynb"))
    nb = json.loads((root / "notebooks" / "00_overview.ipynb").read_text())
    next(c for c in nb["cells"] if c["cell_type"] == "code")["outputs"] = [
        {"output_type": "stream", "name": "stdout", "text": "hello\n"}]
    (root / "notebooks" / "00_overview.ipynb").write_text(json.dumps(nb))
    assert "no preset line" in stored_outputs_problem(root / "notebooks" / "00_overview.ipynb")


def test_the_benchmark_page_shows_the_levels_and_settings_the_code_checks():
    from e2e_course.sim.scenarios import describe_settings, levels_table

    page = (ROOT / "docs" / "site" / "benchmark.md").read_text()
    assert levels_table().strip() in page, "docs/site/benchmark.md: the levels table differs from levels_table()"
    assert describe_settings().strip() in page, "docs/site/benchmark.md: the settings table differs from describe_settings()"
