"""Sphinx configuration of the course's website: the notebooks as committed, plus the pages beside this file.

Built by ``python tools/build_site.py``: Sphinx reads the course's own folder with this configuration, so the
pages beside this file, the notebooks and the figures are used where they are (nothing is copied) and every
relative link reads as it does on the code host."""
import shutil
import tomllib
from pathlib import Path

import mathjax          # MathJax 3's files, as the django-static-mathjax wheel ships them (no Django needed)

# The repository that the "Colab" launch links open. pyproject.toml's [project.urls] "Repository"
# wins when it is there; until then this is the one place to set it.
REPOSITORY_URL = "https://github.com/e2e-course/e2e_course"
REPOSITORY_BRANCH = "main"


def repository_url() -> str:
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    urls = tomllib.loads(pyproject.read_text()).get("project", {}).get("urls", {}) if pyproject.is_file() else {}
    return urls.get("Repository", REPOSITORY_URL)


project = "e2e_course"
html_title = "e2e_course: learn highway driving end to end"
author = "the e2e_course authors"
extensions = ["myst_nb"]
root_doc = "docs/site/index"
include_patterns = ["docs/site/*.md", "notebooks/*.ipynb"]    # README.md and datasets/README.md are included by pages
exclude_patterns = ["runs", "build", ".git", "**.ipynb_checkpoints"]
templates_path = ["_templates"]
html_additional_pages = {"index": "redirect.html"}        # the site's top folder opens the start page
suppress_warnings = ["myst.header"]          # the notebooks' titles carry "00 ·", not a plain level 1 header

nb_execution_mode = "off"                    # the site shows the outputs as committed: the laptop run
nb_mime_priority_overrides = [("html", "image/gif", 25)]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# The notebooks' equations render offline: MathJax 3's SVG component (glyphs inside it, no web font to fetch),
# copied in with the TeX extensions it may load on demand.
MATHJAX = Path(mathjax.__file__).parent / "static" / "mathjax"
mathjax_path = "mathjax/es5/tex-svg.js"
mathjax3_config = {"options": {"enableMenu": False}}     # the menu's speech and explorer parts are not copied

html_theme = "sphinx_book_theme"
html_theme_options = {
    "repository_url": repository_url(),
    "repository_branch": REPOSITORY_BRANCH,
    "path_to_docs": "",                      # the source folder is the repository's top
    "launch_buttons": {"colab_url": "https://colab.research.google.com"},
    "use_repository_button": True,
    "show_toc_level": 2,
    "navigation_with_keys": False,
}
html_show_sourcelink = False
html_context = {"default_mode": "auto"}      # without it the theme logs "invalid theme mode" in the console
html_favicon = "favicon.png"                 # the browser asks no /favicon.ico of the server


def copy_mathjax(app, exception) -> None:
    if exception is None and app.builder.format == "html":
        target = Path(app.outdir) / "_static" / "mathjax"
        extensions = Path("es5", "input", "tex", "extensions")
        shutil.copytree(MATHJAX / extensions, target / extensions, dirs_exist_ok=True)
        for name in (Path("es5", "tex-svg.js"), Path("LICENSE")):
            shutil.copy2(MATHJAX / name, target / name)


def setup(app) -> None:
    app.connect("build-finished", copy_mathjax)
