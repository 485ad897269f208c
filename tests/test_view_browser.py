"""``ostlab view`` in a real headless Chromium (SPEC.md chapter 23, R2302-R2307).

The page is loaded from ``file://``, seeked through its JS API (``window.ostlabView``), and its
world at each step compared with ``ostlab replay TRACE --at STEP --json``.  Chromium comes from
Debian's ``chromium`` and ``chromium-driver`` packages (``.ci/run`` installs them where it can);
Selenium drives it with the system chromedriver, so nothing is downloaded.  Without a browser
the tests are skipped with the reason.  ``OSTLAB_VIEW_SCREENSHOTS=DIR`` keeps the screenshots
(the README's are made that way).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile

import pytest
from click.testing import CliRunner

from ostlab.cli import cli

CHROMIUM = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"),
                             shutil.which("google-chrome")) if p), None)
DRIVER = shutil.which("chromedriver")
try:
    import selenium  # noqa: F401
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    HAVE_SELENIUM = True
except ImportError:  # pragma: no cover - the test extras install it
    HAVE_SELENIUM = False

REASON = ("no browser: needs Debian's chromium and chromium-driver (apt-get install -y chromium chromium-driver) "
          "and selenium (pip install -e '.[test]')")
pytestmark = pytest.mark.skipif(not (CHROMIUM and DRIVER and HAVE_SELENIUM), reason=REASON)


def invoke(*args):
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    """The default run, and the same run with agent 3 crashing at step 2000 (they part there)."""
    d = tmp_path_factory.mktemp("view")
    a, b = str(d / "default.mcap"), str(d / "crash.mcap")
    invoke("run", "--engine", "fast", "--trace", a)
    invoke("run", "--engine", "fast", "--crash", "3@2000", "--trace", b)
    invoke("view", a, "--out", str(d / "one.html"))
    invoke("view", a, b, "--out", str(d / "two.html"))
    return {"a": a, "b": b, "one": str(d / "one.html"), "two": str(d / "two.html")}


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium, isolated: no network services, a fresh profile."""
    profile = tempfile.mkdtemp(prefix="ostlab-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
                f"--user-data-dir={profile}", "--window-size=1400,1300"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def load(driver, path):
    driver.get("file://" + os.path.abspath(path))
    assert driver.execute_script("return document.body.dataset.ready") == "1"
    errors = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, errors


def replay_at(trace, step):
    return json.loads(invoke("replay", trace, "--at", str(step), "--json").output)


def seek(driver, step, pane=0):
    driver.execute_script(f"window.ostlabView.seek({step})")
    return driver.execute_script(f"return window.ostlabView.state({pane})")


def test_R2302_the_page_world_at_a_step_equals_replay_at(browser, traces):
    """R2302: at every seeked step, each pane's world is exactly ``replay --at STEP --json``."""
    load(browser, traces["one"])
    last = browser.execute_script("return window.ostlabView.last")
    steps = [0, 1, 99, 100, 1234, 3797, 4100, 6000, last - 1, last]
    for k in steps:
        assert seek(browser, k) == replay_at(traces["a"], k), k
    # a negative control: a neighbouring step differs somewhere, so the comparison can fail
    assert seek(browser, 1235) != replay_at(traces["a"], 1234)


def test_R2302_two_panes_each_equal_their_trace_and_crashes_show(browser, traces):
    """R2302, R2301: with two traces, pane B is trace B's world; a crashed agent is reported down."""
    load(browser, traces["two"])
    lasts = browser.execute_script("return window.ostlabView.lasts")
    for k in (0, 1999, 2000, 2001, 3000, lasts[1]):
        assert seek(browser, k, 0) == replay_at(traces["a"], k)
        assert seek(browser, k, 1) == replay_at(traces["b"], k)
    seek(browser, 2001)
    assert browser.execute_script("return window.ostlabView.down(1)") == [3]
    assert browser.execute_script("return window.ostlabView.down(0)") == []
    status = browser.find_element(By.ID, "status-1").text
    assert "crashed: 3" in status


def test_R2303_messages_in_flight_are_drawn_from_the_flights(browser, traces):
    """R2303, R1253: the page's messages in flight at a step are the data's flights covering it."""
    import re as _re

    page = open(traces["one"], encoding="utf-8").read()
    data = json.loads(_re.search(r'id="ostlab-data">(.*?)</script>', page, _re.S).group(1).replace("<\\/", "</"))
    flights = data["traces"][0]["flights"]
    k = flights[len(flights) // 2][0]
    want = sorted([f[2], f[3]] for f in flights if f[0] <= k <= f[1])
    load(browser, traces["one"])
    seek(browser, k)
    got = sorted(x[:2] for x in browser.execute_script("return window.ostlabView.inFlight(0)"))
    assert got == want and got
    assert "message(s) in flight" in browser.find_element(By.ID, "status-0").text


def test_R2304_divergence_marker_jump_and_highlighted_records(browser, traces):
    """R2304: the first divergence is ``ostlab diff``'s; the control jumps there; differing rows are marked."""
    report = json.loads(CliRunner().invoke(cli, ["diff", traces["a"], traces["b"], "--json"]).output)
    load(browser, traces["two"])
    view = browser.execute_script("return window.ostlabView.divergence")
    assert view == report["first_divergence"]["step"] == 2000
    seek(browser, 10)
    assert browser.find_element(By.ID, "divmark").is_displayed()
    browser.find_element(By.ID, "b-div").click()
    assert browser.execute_script("return window.ostlabView.step") == 2000
    rows = browser.execute_script("return window.ostlabView.logRows(1)")
    assert rows[-1][0] == 2000 and rows[-1][3] is True  # B's fault record at 2000 differs
    assert browser.find_elements(By.CSS_SELECTOR, "#log-1 .row.first")
    seek(browser, 1500)
    assert not any(r[3] for r in browser.execute_script("return window.ostlabView.logRows(0)"))


def test_R2303_controls_keys_and_filters(browser, traces):
    """R2303, R2305: buttons, keys and the play loop move the cursor; the log filters by agent and channel."""
    load(browser, traces["one"])
    seek(browser, 500)
    body = browser.find_element(By.TAG_NAME, "body")
    body.send_keys(Keys.ARROW_RIGHT)
    assert browser.execute_script("return window.ostlabView.step") == 501
    body.send_keys(Keys.SHIFT, Keys.ARROW_LEFT)
    assert browser.execute_script("return window.ostlabView.step") == 401
    browser.find_element(By.ID, "b-fwd").click()
    assert browser.execute_script("return window.ostlabView.step") == 402
    browser.find_element(By.ID, "b-end").click()
    last = browser.execute_script("return window.ostlabView.last")
    assert browser.execute_script("return window.ostlabView.step") == last
    body.send_keys(Keys.HOME)
    assert browser.execute_script("return window.ostlabView.step") == 0
    browser.find_element(By.ID, "b-play").click()
    browser.execute_script("return new Promise(r => setTimeout(r, 400))")
    browser.find_element(By.ID, "b-play").click()
    assert browser.execute_script("return window.ostlabView.playing") is False
    assert browser.execute_script("return window.ostlabView.step") > 0
    seek(browser, 3000)
    from selenium.webdriver.support.ui import Select

    Select(browser.find_element(By.ID, "f-agent")).select_by_value("4")
    rows = browser.execute_script("return window.ostlabView.logRows(0)")
    assert rows and all(r[2] == 4 for r in rows)
    Select(browser.find_element(By.ID, "f-agent")).select_by_value("all")
    browser.find_element(By.CSS_SELECTOR, 'input[data-channel="fsa"]').click()
    rows = browser.execute_script("return window.ostlabView.logRows(0)")
    assert rows and all(r[1] != 2 for r in rows)  # channel 2 is fsa (R1101 order)
    browser.find_element(By.CSS_SELECTOR, 'input[data-channel="fsa"]').click()


def _shot(browser, name):
    from PIL import Image

    png = browser.get_screenshot_as_png()
    keep = os.environ.get("OSTLAB_VIEW_SCREENSHOTS")
    if keep:
        os.makedirs(keep, exist_ok=True)
        with open(os.path.join(keep, name), "wb") as fh:
            fh.write(png)
    return Image.open(io.BytesIO(png)).convert("RGB")


def test_R2307_screenshots_are_not_blank(browser, traces):
    """R2307: the rendered page has a drawn map and chart: many colours, no single colour dominating."""
    load(browser, traces["one"])
    seek(browser, 5000)
    img = _shot(browser, "view-default.png")
    colors = img.getcolors(maxcolors=1 << 20)
    assert colors is not None and len(colors) > 50
    assert max(c for c, _ in colors) < 0.9 * img.width * img.height
    # the map canvas itself is not empty: count its non-white pixels
    canvas = browser.find_element(By.ID, "map-0")
    data = browser.execute_script(
        "const c = arguments[0], g = c.getContext('2d'), d = g.getImageData(0, 0, c.width, c.height).data;"
        "let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 0 && (d[i] < 240 || d[i + 1] < 240)) n++;"
        "return n;", canvas)
    assert data > 2000
    load(browser, traces["two"])
    browser.execute_script("window.ostlabView.jumpToDivergence(); window.ostlabView.seek(2100)")
    img = _shot(browser, "view-diverging.png")
    assert len(img.getcolors(maxcolors=1 << 20)) > 50
