"""The course's website checked in a real headless browser (Debian's chromium through selenium): built once per
test session by tools/build_site.py, served from build/site/html on a loopback port. Never skipped in CI
(CI=true): without chromium, chromedriver or the docs extra there it fails; elsewhere it skips, saying which."""
import functools
import os
import re
import shutil
import threading
import urllib.request
from dataclasses import dataclass
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urldefrag, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
SITE = ROOT / "build" / "site"
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
MISSING = [what for what, found in [("chromium (apt-get install chromium)", CHROMIUM),
                                    ("chromedriver (apt-get install chromium-driver)", CHROMEDRIVER)] if not found]
try:
    import selenium  # noqa: F401
    import sphinx  # noqa: F401
except ImportError:
    MISSING.append('the docs extra (pip install -e ".[docs]")')

NEEDS = "the website's browser tests need " + ", ".join(MISSING)
pytestmark = [pytest.mark.browser, pytest.mark.skipif(bool(MISSING) and not os.environ.get("CI"), reason=NEEDS)]


@pytest.fixture(scope="session", autouse=True)
def browser_installed():
    if MISSING:
        pytest.fail(f"CI is set but {NEEDS}: .ci/run installs them")

WAIT_FOR_IMAGES = """
const done = arguments[arguments.length - 1];
const images = Array.from(document.images);
images.forEach(img => { img.loading = "eager"; });
Promise.all(images.map(img => img.complete ? null : new Promise(settle => {
    img.addEventListener("load", settle); img.addEventListener("error", settle); })))
  .then(() => done(images.map(img => [img.currentSrc || img.src, img.naturalWidth])));
"""
RESOURCES = """return [...Array.from(document.scripts, s => s.src), ...Array.from(document.images, i => i.src),
  ...Array.from(document.querySelectorAll("link[rel=stylesheet], link[rel=preload]"), l => l.href)].filter(Boolean);"""


@dataclass(frozen=True)
class Visit:
    """What one page showed in the browser."""
    status: int
    title: str
    heading: str
    console_errors: list
    images: list          # [src, naturalWidth]
    links: list           # every <a href>, resolved
    resources: list       # scripts, images and stylesheets it loaded


class QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


class LoopbackServer(ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        pass                          # the browser drops connections it no longer needs; a missing file is a 404


# Module scope: chromium and the server end with these tests, not after every notebook of the session.
@pytest.fixture(scope="module")
def site_html() -> Path:
    from build_site import build

    build(ROOT, SITE)
    return SITE / "html"


@pytest.fixture(scope="module")
def base_url(site_html):
    server = LoopbackServer(("127.0.0.1", 0), functools.partial(QuietHandler, directory=str(site_html)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/"
    server.shutdown()
    server.server_close()
    thread.join(timeout=10)


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1280,1600"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(120)
    driver.set_script_timeout(120)
    yield driver
    driver.quit()


def page_paths(html: Path) -> list[str]:
    """Every page of the site (the theme's own templates under _static are not pages)."""
    return sorted(p.relative_to(html).as_posix() for p in html.rglob("*.html") if p.parts[len(html.parts)] != "_static")


def content_pages(html: Path) -> list[str]:
    return [p for p in page_paths(html) if p.startswith(("docs/site/", "notebooks/"))]


def status_of(url: str) -> int:
    with urllib.request.urlopen(url, timeout=60) as response:
        return response.status


def visit(browser, url: str) -> Visit:
    browser.get_log("browser")                       # drop what earlier pages logged
    browser.get(url)
    images = browser.execute_async_script(WAIT_FOR_IMAGES)
    heading = browser.execute_script('return document.querySelector("article h1")?.textContent ?? "";')
    return Visit(status=status_of(url), title=browser.title, heading=heading.strip().rstrip("#¶").strip(),
                 console_errors=[e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"],
                 images=images, links=browser.execute_script("return Array.from(document.links, a => a.href);"),
                 resources=browser.execute_script(RESOURCES))


@pytest.fixture(scope="module")
def visits(site_html, base_url, browser) -> dict[str, Visit]:
    return {path: visit(browser, base_url + path) for path in content_pages(site_html) + ["search.html", "genindex.html"]}


def test_every_page_returns_200_and_renders_its_title(visits, site_html):
    assert len([p for p in visits if p.startswith("notebooks/")]) == len(NOTEBOOKS)
    assert {"docs/site/index.html", "docs/site/benchmark.html", "docs/site/figures.html"} <= set(visits)
    for path, seen in visits.items():
        assert seen.status == 200, path
        assert seen.title.strip(), f"{path}: no title"
        if path in content_pages(site_html):
            assert seen.heading and seen.title.startswith(seen.heading), f"{path}: {seen.title!r}, {seen.heading!r}"


def test_the_top_folder_opens_the_start_page(browser, base_url):
    from selenium.webdriver.support.ui import WebDriverWait

    assert status_of(base_url) == 200
    browser.get(base_url)
    WebDriverWait(browser, 30).until(lambda d: d.current_url.endswith("/docs/site/index.html"))


def test_no_javascript_console_errors(visits):
    errors = {path: seen.console_errors for path, seen in visits.items() if seen.console_errors}
    assert errors == {}


def test_every_image_loaded_including_the_figures_and_the_start_page_gif(visits):
    broken = {path: [src for src, width in seen.images if width == 0] for path, seen in visits.items()}
    assert {path: srcs for path, srcs in broken.items() if srcs} == {}
    assert any(src.endswith("laptop-pilotnet-cruise.gif") for src, _ in visits["docs/site/index.html"].images)
    assert any(src.endswith("laptop-benchmark.png") for src, _ in visits["docs/site/figures.html"].images)
    for nb in NOTEBOOKS:
        figures = [src for src, _ in visits[f"notebooks/{nb.stem}.html"].images if "/_images/" in src]
        assert figures or nb.stem.startswith("07"), f"{nb.name}: no figure from its stored outputs on its page"


def test_the_site_works_offline(visits, base_url):
    outside = {path: [r for r in seen.resources if not r.startswith((base_url, "data:"))] for path, seen in visits.items()}
    assert {path: found for path, found in outside.items() if found} == {}


def test_every_internal_link_resolves(visits, base_url):
    ids_of: dict[str, set] = {}
    broken = []
    for path, seen in visits.items():
        for link in {link for link in seen.links if link.startswith(base_url)}:
            page, fragment = urldefrag(link)
            if page not in ids_of:
                try:
                    with urllib.request.urlopen(page, timeout=60) as response:
                        ids_of[page] = set(re.findall(r'\bid="([^"]+)"', response.read().decode("utf-8", "replace")))
                except OSError as exc:
                    ids_of[page] = None
                    broken.append(f"{path} -> {link}: {exc}")
            if ids_of[page] is not None and fragment and fragment not in ids_of[page]:
                broken.append(f"{path} -> {link}: no #{fragment} there")
    assert broken == []


def test_every_notebook_page_opens_in_colab(visits):
    for nb in NOTEBOOKS:
        links = [link for link in visits[f"notebooks/{nb.stem}.html"].links
                 if link.startswith("https://colab.research.google.com/github/")]
        assert links and links[0].endswith(f"/blob/main/notebooks/{nb.name}"), f"{nb.name}: {links}"


def test_the_sidebar_lists_the_notebooks_in_their_order(browser, base_url):
    from selenium.webdriver.common.by import By

    browser.get(base_url + "docs/site/index.html")
    nav = [a.get_attribute("href") for a in browser.find_elements(By.CSS_SELECTOR, "nav.bd-docs-nav a.reference")]
    chapters = [urlsplit(href).path.rsplit("/", 1)[-1] for href in nav if "/notebooks/" in href]
    assert chapters == [f"{nb.stem}.html" for nb in NOTEBOOKS]


def search_first_hit(browser, base_url, word: str) -> str:
    """Type ``word`` into the start page's search box; open the first hit and return its address."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support import expected_conditions as shown
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(base_url + "docs/site/index.html")
    next(b for b in browser.find_elements(By.CSS_SELECTOR, "button.search-button-field") if b.is_displayed()).click()
    box = WebDriverWait(browser, 30).until(shown.visibility_of_element_located(
        (By.CSS_SELECTOR, "#pst-search-dialog input[name=q]")))
    box.send_keys(word, Keys.ENTER)
    WebDriverWait(browser, 60).until(lambda d: "found" in d.find_element(By.ID, "search-results").text)
    first = browser.find_element(By.CSS_SELECTOR, "#search-results ul.search li a")
    first.click()
    WebDriverWait(browser, 60).until(lambda d: "search.html" not in d.current_url)
    return browser.current_url


@pytest.mark.parametrize("word", ["PilotNet", "autonomy"])
def test_search_finds_the_word_and_its_first_hit_opens_a_notebook(browser, base_url, word):
    opened = search_first_hit(browser, base_url, word)
    assert "/notebooks/" in opened, opened
    assert status_of(urldefrag(opened)[0]) == 200


def not_blank(png: Path) -> bool:
    from PIL import Image, ImageStat

    with Image.open(png) as image:
        return ImageStat.Stat(image.convert("L")).stddev[0] > 10


def test_screenshots_of_the_start_page_and_the_benchmark_figure(browser, base_url):
    from selenium.webdriver.common.by import By

    shots = SITE / "screenshots"
    shots.mkdir(parents=True, exist_ok=True)
    browser.get(base_url + "docs/site/index.html")
    browser.execute_async_script(WAIT_FOR_IMAGES)
    browser.save_screenshot(str(shots / "start-page.png"))
    browser.get(base_url + "notebooks/04_closed_loop_inference.html")
    figure = browser.find_element(By.XPATH, "//div[contains(@class, 'cell_input')][contains(., 'plot_suite(')]"
                                            "/following-sibling::div[contains(@class, 'cell_output')]//img")
    browser.execute_script("arguments[0].scrollIntoView();", figure)
    browser.execute_async_script(WAIT_FOR_IMAGES)
    figure.screenshot(str(shots / "04-benchmark-figure.png"))
    for name in ("start-page.png", "04-benchmark-figure.png"):
        assert (shots / name).stat().st_size > 10_000 and not_blank(shots / name), name
