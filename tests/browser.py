"""Helpers for tests that open HTML in a real browser: Debian's headless Chromium, driven by
Selenium through Debian's chromedriver (never Selenium Manager, which would download one).

Not a test module. Tests use it as::

    from browser import browser_fixture, figures_loaded

    browser = browser_fixture()          # one Chromium for the module

    def test_report(browser, tmp_path):
        page = browser.open(tmp_path / "report.html")
        assert page.console_errors() == []
        assert all(f["drawn"] > 0 for f in figures_loaded(page) if f["kind"] == "svg")

or, for a single page, ``with open_page(path) as page: ...``. When no browser can run, the
fixture skips the test with the reason, except under ``CI=true``, where it fails it: CI must
not skip the browser tests silently.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

#: Where Debian's ``chromium`` and ``chromium-driver`` packages put the executables.
DEBIAN_CHROMIUM = "/usr/bin/chromium"
DEBIAN_CHROMEDRIVER = "/usr/bin/chromedriver"

#: Window width of every page, in CSS pixels (the height grows to the page for screenshots).
WINDOW_WIDTH = 1280
WINDOW_HEIGHT = 900

#: Chromium flags: headless, as root (no sandbox), and no background traffic, which the
#: closed network here would refuse (and which would put noise in the console log).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--disable-extensions",
                  "--disable-dev-shm-usage", f"--window-size={WINDOW_WIDTH},{WINDOW_HEIGHT}")

#: Elements of an SVG that draw something (those inside <defs>, <clipPath>... do not count).
DRAWN_SVG = "path,line,polyline,polygon,text,rect,circle,ellipse,use,image"
NOT_DRAWN_SVG = "defs,clipPath,mask,marker,pattern,symbol"

_FIGURES_JS = f"""
const drawnSel = {DRAWN_SVG!r}, hiddenSel = {NOT_DRAWN_SVG!r};
const label = (el) => {{
  const fig = el.closest('figure');
  if (!fig) return '';
  const cap = fig.querySelector('figcaption');
  return fig.id || (cap ? cap.textContent.trim().slice(0, 60) : '');
}};
const out = [];
document.querySelectorAll('figure svg').forEach((svg, i) => {{
  if (svg.parentElement.closest('svg')) return;  // nested in another svg: counted there
  const r = svg.getBoundingClientRect();
  const drawn = [...svg.querySelectorAll(drawnSel)].filter(e => !e.closest(hiddenSel)).length;
  out.push({{kind: 'svg', index: i, figure: label(svg), width: r.width, height: r.height,
            drawn: drawn}});
}});
[...document.images].forEach((img, i) => {{
  const r = img.getBoundingClientRect();
  out.push({{kind: 'img', index: i, figure: label(img), src: img.getAttribute('src') || '',
            complete: img.complete, naturalWidth: img.naturalWidth,
            width: r.width, height: r.height}});
}});
return out;
"""


def _is_ci() -> bool:
    """Whether the environment says this is a CI run (``CI=true``, ``1`` or ``yes``)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def _executable(name: str, debian_path: str) -> str | None:
    """Path of an executable: on PATH, else where Debian puts it, else None."""
    found = shutil.which(name)
    if found:
        return found
    return debian_path if os.access(debian_path, os.X_OK) else None


class Page:
    """One loaded page of a :class:`Browser`.

    Parameters
    ----------
    driver : selenium.webdriver.Chrome
        The browser showing the page.
    url : str
        The address it loaded.
    """

    def __init__(self, driver: Any, url: str) -> None:
        self.driver = driver
        self.url = url
        self._log: list[dict[str, Any]] = []

    def console(self) -> list[dict[str, Any]]:
        """Every browser log entry since the page was opened.

        Returns
        -------
        list of dict
            Selenium's entries (``level``, ``message``, ``source``, ``timestamp``); sources
            include ``javascript`` (uncaught exceptions), ``network`` (failed loads) and
            ``console-api`` (``console.*`` calls).
        """
        self._log += self.driver.get_log("browser")  # reading the log empties it: keep it
        return list(self._log)

    def console_errors(self) -> list[dict[str, Any]]:
        """The entries at level SEVERE: console errors, uncaught exceptions, failed loads.

        Returns
        -------
        list of dict
            The SEVERE entries of :meth:`console`.
        """
        return [e for e in self.console() if e["level"] == "SEVERE"]

    def failed_loads(self) -> list[dict[str, Any]]:
        """The resources (images, scripts, styles...) that did not load.

        Returns
        -------
        list of dict
            The SEVERE entries of :meth:`console` from the network.
        """
        return [e for e in self.console_errors() if e.get("source") == "network"]

    def run_js(self, script: str, *args: Any) -> Any:
        """Run JavaScript in the page and return what it returns.

        Parameters
        ----------
        script : str
            The body of a function: ``return document.title``.
        *args
            Its arguments, as ``arguments[0]``, ``arguments[1]``...

        Returns
        -------
        object
            The returned value converted by Selenium (numbers, strings, lists, dicts,
            elements).
        """
        return self.driver.execute_script(script, *args)

    def texts(self, selector: str) -> list[str]:
        """The visible text of every element matching a CSS selector.

        Parameters
        ----------
        selector : str
            A CSS selector.

        Returns
        -------
        list of str
            The rendered text (as a user sees it, hidden parts left out), in document order.
        """
        from selenium.webdriver.common.by import By

        return [el.text for el in self.driver.find_elements(By.CSS_SELECTOR, selector)]

    def text(self, selector: str) -> str:
        """The visible text of the first element matching a CSS selector.

        Parameters
        ----------
        selector : str
            A CSS selector.

        Returns
        -------
        str
            Its rendered text.

        Raises
        ------
        LookupError
            If nothing matches.
        """
        found = self.texts(selector)
        if not found:
            raise LookupError(f"no element matches {selector!r} in {self.url}")
        return found[0]

    def count(self, selector: str) -> int:
        """How many elements match a CSS selector.

        Parameters
        ----------
        selector : str
            A CSS selector.

        Returns
        -------
        int
            The number of matching elements.
        """
        return int(self.run_js("return document.querySelectorAll(arguments[0]).length",
                               selector))

    def screenshot(self, path: str | os.PathLike[str]) -> Path:
        """Save a screenshot of the whole page (not only the window) as a PNG.

        Parameters
        ----------
        path : str or path-like
            Where to write it.

        Returns
        -------
        pathlib.Path
            The path written.
        """
        metrics = self.driver.execute_cdp_cmd("Page.getLayoutMetrics", {})
        size = metrics.get("cssContentSize") or metrics["contentSize"]
        clip = {"x": 0, "y": 0, "width": max(WINDOW_WIDTH, size["width"]),
                "height": max(1, size["height"]), "scale": 1}
        shot = self.driver.execute_cdp_cmd(
            "Page.captureScreenshot",
            {"format": "png", "captureBeyondViewport": True, "clip": clip})
        out = Path(path)
        out.write_bytes(base64.b64decode(shot["data"]))
        return out


class Browser:
    """A headless Debian Chromium driven by Selenium, with a fresh empty profile.

    Parameters
    ----------
    chromium : str, optional
        The Chromium executable; found on PATH or at /usr/bin/chromium when not given.
    chromedriver : str, optional
        The chromedriver executable; found on PATH or at /usr/bin/chromedriver when not given.
    """

    def __init__(self, chromium: str | None = None, chromedriver: str | None = None) -> None:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        chromium = chromium or _executable("chromium", DEBIAN_CHROMIUM)
        chromedriver = chromedriver or _executable("chromedriver", DEBIAN_CHROMEDRIVER)
        if chromium is None or chromedriver is None:
            raise FileNotFoundError("chromium or chromedriver not found (apt-get install -y "
                                    "chromium chromium-driver)")
        self._profile = tempfile.TemporaryDirectory(prefix="robustrel-chromium-")
        options = webdriver.ChromeOptions()
        options.binary_location = chromium  # given binary and driver: no Selenium Manager
        for flag in CHROMIUM_FLAGS:
            options.add_argument(flag)
        options.add_argument(f"--user-data-dir={self._profile.name}")
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        try:
            self.driver = webdriver.Chrome(service=Service(chromedriver), options=options)
        except BaseException:
            self._profile.cleanup()
            raise
        self.driver.set_page_load_timeout(30)
        self.driver.set_script_timeout(10)

    def open(self, path: str | os.PathLike[str]) -> Page:
        """Load a file (or a URL) and wait until it has loaded and painted.

        Parameters
        ----------
        path : str or path-like
            An HTML file, or an address with a scheme (``http://``, ``file://``, ``data:``).

        Returns
        -------
        Page
            The loaded page; its console holds only what this page logged.
        """
        text = os.fspath(path)
        url = text if "://" in text or text.startswith("data:") else Path(text).resolve().as_uri()
        self.driver.get_log("browser")  # drop what an earlier page logged
        self.driver.get(url)
        self.driver.execute_async_script(  # after the load event, two frames: painted
            "const done = arguments[arguments.length - 1];"
            "const frames = () => requestAnimationFrame(() => requestAnimationFrame(done));"
            "if (document.readyState === 'complete') frames();"
            "else addEventListener('load', frames);")
        return Page(self.driver, url)

    def close(self) -> None:
        """Quit the browser and remove its profile."""
        try:
            self.driver.quit()
        finally:
            self._profile.cleanup()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@functools.cache
def browser_available() -> str | None:
    """Whether a headless Chromium can be started here (checked once, by starting one).

    Returns
    -------
    str or None
        None when it can; otherwise why not (selenium missing, an executable missing, or the
        error from starting it).
    """
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    for name, debian in (("chromium", DEBIAN_CHROMIUM), ("chromedriver", DEBIAN_CHROMEDRIVER)):
        if _executable(name, debian) is None:
            return f"{name} not found (apt-get install -y chromium chromium-driver)"
    try:
        Browser().close()
    except Exception as exc:  # any failure to start is a reason not to run
        first = (str(exc).strip().splitlines() or [""])[0]
        return f"headless chromium did not start: {type(exc).__name__}: {first}"
    return None


def require_browser() -> None:
    """Skip the calling test when no browser can run, or fail it under ``CI=true``.

    Raises
    ------
    pytest.skip.Exception
        Outside CI, with the reason from :func:`browser_available`.
    pytest.fail.Exception
        Under CI, with the same reason: CI must not skip browser tests silently.
    """
    reason = browser_available()
    if reason is None:
        return
    if _is_ci():
        pytest.fail(f"CI=true but the browser tests cannot run: {reason}", pytrace=False)
    pytest.skip(reason)


@contextlib.contextmanager
def open_page(path: str | os.PathLike[str]) -> Iterator[Page]:
    """Open one page in a browser of its own, closed on leaving the block.

    Parameters
    ----------
    path : str or path-like
        An HTML file or an address, as for :meth:`Browser.open`.

    Yields
    ------
    Page
        The loaded page.
    """
    require_browser()
    with Browser() as browser:
        yield browser.open(path)


def browser_fixture(scope: str = "module") -> Callable[..., Any]:
    """A pytest fixture giving one :class:`Browser` for the scope, after
    :func:`require_browser`. Assign it to a name in the test module: ``browser =
    browser_fixture()``.

    Parameters
    ----------
    scope : str
        The pytest scope: ``"module"`` (the default) starts one browser per test module.

    Returns
    -------
    callable
        The fixture.
    """

    @pytest.fixture(scope=scope)
    def _browser() -> Iterator[Browser]:
        require_browser()
        with Browser() as browser:
            yield browser

    return _browser


def figures_loaded(page: Page) -> list[dict[str, Any]]:
    """What every figure of a page drew: each inline <svg> inside a <figure>, and each <img>.

    Parameters
    ----------
    page : Page
        A loaded page.

    Returns
    -------
    list of dict
        For an svg: ``kind='svg'``, ``index``, ``figure`` (the figure's id, or the start of
        its caption), ``width`` and ``height`` (getBoundingClientRect, CSS pixels) and
        ``drawn`` (its path, line, polyline, polygon, text, rect, circle, ellipse, use and
        image elements outside defs, clipPath, mask, marker, pattern and symbol). For an img:
        ``kind='img'``, ``index``, ``figure``, ``src``, ``complete``, ``naturalWidth`` (0 when
        it failed to load), ``width`` and ``height``.
    """
    return list(page.run_js(_FIGURES_JS))


def figure_problems(page: Page) -> list[str]:
    """The figures that drew nothing: a line for each empty or zero-sized svg, and each image
    that did not load. An empty list means every figure rendered.

    Parameters
    ----------
    page : Page
        A loaded page.

    Returns
    -------
    list of str
        One description per failing figure.
    """
    problems = []
    for f in figures_loaded(page):
        name = f"{f['kind']} #{f['index']} {f['figure']!r}"
        if f["kind"] == "svg" and not (f["width"] > 0 and f["height"] > 0 and f["drawn"] > 0):
            problems.append(f"{name}: {f['width']}x{f['height']} px, {f['drawn']} drawn")
        elif f["kind"] == "img" and not (f["complete"] and f["naturalWidth"] > 0):
            problems.append(f"{name}: {f['src']!r} did not load")
    return problems
