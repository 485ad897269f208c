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


def invoke(*args, ok=(0,)):
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code in ok, result.output
    return result


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    """The default run, and the same run with agent 3 crashing at step 2000 (they part there)."""
    d = tmp_path_factory.mktemp("view")
    a, b = str(d / "default.mcap"), str(d / "crash.mcap")
    invoke("run", "--engine", "fast", "--trace", a)
    invoke("run", "--engine", "fast", "--crash", "3@2000", "--trace", b, ok=(0, 1))  # a deadlock: exit 1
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


# ---- the viewer at any M (R2315-R2318) --------------------------------------------------------

@pytest.fixture(scope="module")
def big(tmp_path_factory):
    """The issue's run: N = 10, M = 200 (seed 3), 35,462 steps, and its page."""
    d = tmp_path_factory.mktemp("view200")
    scen, trace, page = str(d / "s.json"), str(d / "big.mcap"), str(d / "big.html")
    invoke("scenario", "generate", "-n", "10", "-m", "200", "-s", "3", "--out", scen)
    invoke("run", scen, "--trace", trace)
    invoke("view", trace, "--out", page)
    return {"trace": trace, "page": page}


def _scroll(browser):
    return browser.execute_script("return [document.documentElement.scrollWidth, document.documentElement.clientWidth]")


def test_R2315_the_m200_page_fits_its_window(browser, big):
    """R2315, R2307: at M = 200 in a 1,400 px window the page never scrolls sideways, at any step, the log
    beside the map; the screenshot is kept as view-m200.png. Negative control: an unfolded id list that
    may not wrap (what the page had) widens it."""
    load(browser, big["page"])
    for k in (0, 30, 5000, browser.execute_script("return window.ostlabView.last")):
        seek(browser, k)
        width, client = _scroll(browser)
        assert width <= client, (k, width, client)
    seek(browser, 5000)
    img = _shot(browser, "view-m200.png")
    colors = img.getcolors(maxcolors=1 << 20)
    assert colors is not None and len(colors) > 50 and max(c for c, _ in colors) < 0.9 * img.width * img.height
    log = browser.find_element(By.ID, "log-0").rect
    map_ = browser.find_element(By.ID, "map-0").rect
    assert log["x"] > map_["x"] + map_["width"] - 1 and log["y"] < 400  # the log is beside the map, above the fold
    # the summary folds each agent's ~100 objects; opened, the list wraps inside the pane
    browser.execute_script("document.querySelectorAll('td.objs details').forEach(d => d.open = true)")
    assert _scroll(browser)[0] <= _scroll(browser)[1]
    browser.execute_script("document.querySelectorAll('td.objs').forEach(t => t.style.whiteSpace = 'nowrap');"
                           "document.querySelectorAll('table.agents').forEach(t => t.style.tableLayout = 'auto')")
    width, client = _scroll(browser)
    assert width > client  # the check sees a page that scrolls sideways
    browser.set_window_size(900, 1300)  # a narrower window stacks the log under the panes
    try:
        load(browser, big["page"])
        seek(browser, 5000)
        width, client = _scroll(browser)
        assert width <= client
    finally:
        browser.set_window_size(1400, 1300)


#: R2316: records and the sentences the spec gives them
SENTENCES = [
    ("fsa", {"agent": 0, "module": "motion", "from": "SWEEPING", "to": "HELPING", "event": "next_object",
             "target": 17}, "agent 0 motion: SWEEPING -> HELPING on next_object, target 17"),
    ("fsa", {"agent": 2, "module": "agent", "from": "SEARCHING", "to": "SELECTING", "event": "search_done"},
     "agent 2: SEARCHING -> SELECTING on search_done"),
    ("message_sent", {"id": 0, "kind": "found", "from": 0, "to": [1, 2, 3, 4, 5, 6, 7, 8, 9], "deliver_at": 27,
                      "payload": {"object": 10}}, "agent 0 sends found #0 to 9 agents (object=10), due at step 27"),
    ("message_delivered", {"id": 3, "kind": "offer", "from": 4, "to": 1, "copy": 1},
     "agent 1 receives offer #3 from agent 4; copy=1"),
    ("object", {"object": 130, "event": "pickup", "agents": [1, 2], "position": [294, 17]},
     "object 130 picked up by agents 1, 2 at (294, 17)"),
    ("decision", {"agent": 0, "round": 0, "selections": [[0, 1], [1, 40]], "opt": 48, "threshold": 4000,
                  "assigned": [6], "start": 4000, "finish": 4321},
     "agent 0 closes round 0: object 48 to agent 6, steps 4000 to 4321 (2 selections); threshold=4000"),
    ("schedule", {"agent": 1, "makespan": 90, "schedule": [{"object": 0, "agents": [1], "start": 1, "finish": 9},
                                                            {"object": 1, "agents": [0], "start": 2, "finish": 90}]},
     "agent 1 adopts a schedule of 2 tasks, makespan 90 (1 its own)"),
    ("keyframe", {"agents": 10, "objects": 200}, "keyframe: 10 agents, 200 objects"),
    ("summary", {"verdict": "finished", "makespan": 35461, "steps": 35462, "delivered": 200, "objects": 200},
     "summary: verdict finished, makespan 35461, steps 35462, 200/200 delivered"),
    ("fault", {"fault": "crash", "agent": 3, "state": "SEARCHING"}, "fault crash: agent=3, state=SEARCHING"),
]


def test_R2316_log_rows_read_as_text_with_the_json_a_click_away(browser, traces):
    """R2316: each channel's sentence; every row shown is text (no raw JSON); a click shows the record with
    its step exactly as the trace holds it, a second click hides it."""
    load(browser, traces["one"])
    for channel, rec, want in SENTENCES:
        assert browser.execute_script("return window.ostlabView.describe(arguments[0], arguments[1])",
                                      channel, rec) == want
    seek(browser, 3800)
    texts = browser.execute_script("return window.ostlabView.logText(0)")
    assert texts and not any(t.lstrip().startswith("{") for t in texts)
    rows = browser.find_elements(By.CSS_SELECTOR, "#log-0 .row")
    assert [r.find_element(By.CSS_SELECTOR, ".tx").text for r in rows] == texts
    row = rows[-1]
    index = int(row.get_attribute("data-index"))
    row.click()
    pre = browser.find_elements(By.CSS_SELECTOR, "#log-0 pre.json")
    assert len(pre) == 1
    from ostlab.traces import open_trace

    with open_trace(traces["a"]) as reader:
        topic, step, rec = list(reader.events())[index]
    shown = json.loads(pre[0].text.split("\n(")[0])
    assert shown == (rec if topic != "keyframe" else {"agents": len(rec["agents"]), "objects": len(rec["objects"]),
                                                      "step": step})
    browser.find_elements(By.CSS_SELECTOR, "#log-0 .row")[-1].click()
    assert not browser.find_elements(By.CSS_SELECTOR, "#log-0 pre.json")


def _overlap(a, b):
    return min(a[2], b[2]) - max(a[0], b[0]) > 0.5 and min(a[3], b[3]) - max(a[1], b[1]) > 0.5


def test_R2317_labels_cover_no_label_and_no_subarea_number(browser, traces, big):
    """R2317: at steps where agents crowd together (the start at the base, the coordination, carrying),
    no label covers another label or a subarea number; the old fixed offset would have."""
    naive_collides = False
    for page, steps in ((traces["one"], (0, 40, 3800, 4500, 5000, 8000)), (big["page"], (0, 60, 4000, 5000, 20000))):
        load(browser, page)
        for k in steps:
            seek(browser, k)
            drawn = browser.execute_script("return window.ostlabView.labels(0)")
            boxes = [lb["box"] for lb in drawn["labels"]]
            digits = [d["box"] for d in drawn["digits"]]
            assert boxes
            for i, a in enumerate(boxes):
                assert not any(_overlap(a, b) for b in boxes[i + 1:] + digits), (page, k, drawn["labels"][i])
            # negative control: each label just up and right of its marks (what the page did) collides somewhere
            naive = [[lb["mark"][2], lb["mark"][1] - 11, lb["mark"][2] + lb["box"][2] - lb["box"][0], lb["mark"][1]]
                     for lb in drawn["labels"]]
            naive_collides |= any(_overlap(a, b) for i, a in enumerate(naive) for b in naive[i + 1:] + digits)
    assert naive_collides


def test_R2318_chart_ticks_are_round_and_readable(browser, big):
    """R2318: the schedule chart's tick labels are multiples of one 1, 2 or 5 x 10^k unit, at least 4 at
    1,400 px for a 35,462-step run, and none touches the next (at 1,400 and at 900 px)."""
    for width in (1400, 900):
        browser.set_window_size(width, 1300)
        try:
            load(browser, big["page"])
            seek(browser, 100)
            ticks = browser.execute_script("return window.ostlabView.ganttTicks(0)")
        finally:
            browser.set_window_size(1400, 1300)
        steps = [t["step"] for t in ticks]
        unit = steps[1] - steps[0]
        assert steps[0] == 0 and all(b - a == unit for a, b in zip(steps, steps[1:]))
        assert str(unit).rstrip("0") in ("1", "2", "5") and steps[-1] <= 35462 < steps[-1] + unit
        assert len(steps) >= (4 if width == 1400 else 3)
        boxes = [t["box"] for t in ticks]
        assert all(b[0] - a[2] >= 10 for a, b in zip(boxes, boxes[1:])), boxes
