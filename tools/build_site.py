"""Build the course's website: the notebooks as committed (the laptop run, never executed here) and the pages
in docs/site/, with Sphinx, myst-nb and the book theme (``pip install -e .[docs]``).

    python tools/build_site.py [--out build/site]

The notebooks are checked first: one without stored outputs, or whose outputs are not the laptop run, stops
the build with one line naming it. The site is written to ``OUT/html`` (open ``OUT/html/index.html``); the
last line states the build time and the site's size on disk.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from notebook_outputs import stored_outputs_problem

ROOT = Path(__file__).resolve().parents[1]
CONF_DIR = ROOT / "docs" / "site"


class SiteError(Exception):
    """A one-line reason the site cannot be built."""


def check_notebooks(root: Path) -> list[Path]:
    """The course's notebooks in order, each holding the laptop run's outputs; SiteError names the first that does not."""
    notebooks = sorted((root / "notebooks").glob("*.ipynb"))
    if not notebooks:
        raise SiteError(f"no notebooks in {root / 'notebooks'}")
    for path in notebooks:
        problem = stored_outputs_problem(path)
        if problem:
            raise SiteError(f"notebooks/{path.name} {problem}: store them with "
                            f"`python tools/execute_notebooks.py --preset laptop notebooks/{path.name}`")
    return notebooks


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def build(root: Path, out: Path) -> float:
    """Check the notebooks, then run Sphinx over ``root`` into ``out/html``; returns the seconds it took."""
    check_notebooks(root)
    from sphinx.cmd.build import build_main     # the docs extra; not needed to check the notebooks

    t0 = time.perf_counter()
    status = build_main(["-b", "html", "-q", "-W", "--keep-going", "-c", str(CONF_DIR),
                         "-d", str(out / "doctrees"), str(root), str(out / "html")])
    if status:
        raise SiteError(f"sphinx-build failed (exit {status}); its warnings are printed above")
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "site", help="build folder (default build/site)")
    ap.add_argument("--root", type=Path, default=ROOT, help=argparse.SUPPRESS)   # the course folder; tests point it elsewhere
    a = ap.parse_args(argv)
    try:
        seconds = build(a.root.resolve(), a.out.resolve())
    except SiteError as exc:
        print(f"build_site: error: {exc}", file=sys.stderr)
        return 1
    html = a.out / "html"
    pages = len(list(html.rglob("*.html")))
    print(f"site: {html} built in {seconds:.1f} s on {os.cpu_count()} cores, "
          f"{pages} HTML files, {folder_bytes(html) / 1e6:.1f} MB on disk")
    return 0


if __name__ == "__main__":
    sys.exit(main())
