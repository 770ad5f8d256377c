"""A real browser for the report site: Debian's Chromium and ChromeDriver (packages chromium, chromium-driver),
driven by Selenium, headless. Tests skip, saying why, where either is missing."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

# What a reader would notice, asked of the page as rendered: images that did not load, and boxes whose text
# runs past them or past the page (a table may scroll inside its .scroll box; the box itself must fit).
CHECK = """
const problems = [];
for (const img of document.images) {
  if (!img.complete || img.naturalWidth === 0) problems.push('image did not load: ' + img.getAttribute('src'));
}
const width = document.documentElement.clientWidth;
if (document.documentElement.scrollWidth > width + 1)
  problems.push('the page is wider than the window: ' + document.documentElement.scrollWidth + ' > ' + width);
for (const el of document.querySelectorAll('body *')) {
  if (el.closest('.scroll') && !el.classList.contains('scroll')) continue;
  const box = el.getBoundingClientRect();
  const text = (el.textContent || '').trim().slice(0, 60);
  if (box.width > 0 && box.right > width + 1) problems.push('<' + el.tagName.toLowerCase() + '> runs past the page: ' + text);
  if (el.clientWidth > 0 && el.scrollWidth > el.clientWidth + 1 && getComputedStyle(el).overflowX === 'visible')
    problems.push('text overflows its <' + el.tagName.toLowerCase() + '>: ' + text);
}
return problems;
"""


def driver():
    """A headless Chromium under Selenium, its console log kept; skips the test where there is none."""
    if not (CHROMIUM and CHROMEDRIVER):
        pytest.skip("no Chromium/ChromeDriver (apt-get install -y chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install selenium)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--hide-scrollbars",
                 "--window-size=1280,1600"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def check_page(page: Path, screenshot: Path | None = None) -> list[str]:
    """Open ``page`` from file:// and return what is wrong with it: images that did not load, text that overflows,
    console errors. Saves a screenshot of the top of the page to ``screenshot``."""
    browser = driver()
    try:
        browser.get(page.resolve().as_uri())
        problems = list(browser.execute_script(CHECK))
        problems += [f"console {e['level']}: {e['message']}" for e in browser.get_log("browser")
                     if e["level"] in ("SEVERE", "ERROR")]
        if screenshot is not None:
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            browser.save_screenshot(str(screenshot))
        return problems
    finally:
        browser.quit()


PANEL = """
const panel = document.getElementById(arguments[0]);
if (!panel) return null;
const badges = [...panel.querySelectorAll('.badge')].map(b => [b.className, b.textContent,
                                                                b.getBoundingClientRect().width > 0]);
const links = [...panel.querySelectorAll('a')].map(a => [a.href, a.hash && a.pathname === location.pathname
                                                         ? !!document.getElementById(a.hash.slice(1)) : null]);
return [badges, links];
"""


def panel_contents(page: Path, panel_id: str) -> tuple[list, list] | None:
    """The badges (class, text, drawn) and links (absolute href, whether an in-page anchor exists; None for
    another file) of the element ``panel_id`` of ``page`` as Chromium renders it; None if there is none."""
    browser = driver()
    try:
        browser.get(page.resolve().as_uri())
        got = browser.execute_script(PANEL, panel_id)
        return None if got is None else (got[0], got[1])
    finally:
        browser.quit()
