"""The player page in a real browser (issue #18): Debian's headless Chromium driven by selenium through Debian's
chromedriver (given explicitly, so selenium never downloads a browser or a driver).

The page is ``retime --view``'s, made by the CLI from two sample clips. Through the browser: no script errors in
the console, the canvas is not blank, ``#t=0.3`` and ``#t=1.5`` show different figures, the landmark markers on
the strips are the sidecar's count, the play button, the scrubber and the arrow keys change the shown time, and
the fragment follows. Skipped only where Chromium or chromedriver are missing.
"""

from __future__ import annotations

import base64
import io
import json
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from shared_data import SAMPLES

from pipeline.body.kinematics import forward_kinematics
from pipeline.cli.main import main
from pipeline.io.bvh import read_bvh

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")

if not (CHROMIUM.is_file() and CHROMEDRIVER.is_file()):
    pytest.skip(f"browser tests need Debian's chromium and chromium-driver ({CHROMIUM}, {CHROMEDRIVER} missing; "
                "`apt-get install chromium chromium-driver`)", allow_module_level=True)
from selenium import webdriver  # noqa: E402  (the dev extra: a missing client is a failure, not a skip)
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402


@pytest.fixture(scope="module")
def pages(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("player")
    a, b = SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh"
    out, page = d / "b_on_a.bvh", d / "b_on_a.html"
    r = CliRunner().invoke(main, ["retime", "-r", str(a), str(b), "-o", str(out), "-q", "--view", str(page)])
    assert r.exit_code == 0, r.output
    return {"page": page, "sidecar": json.loads((d / "b_on_a.bvh.json").read_text()), "a": a, "b": b, "out": out}


@pytest.fixture(scope="module")
def compare_page(tmp_path_factory) -> Path:
    from pipeline.jobs.compare import compare_job

    d = tmp_path_factory.mktemp("compare")
    written = compare_job(SAMPLES / "walk_4steps.bvh", SAMPLES / "walk_fast.bvh", d, taus=(0.5,),
                          methods=("linear", "elastic-landmarks"), figures=False)  # the page without the PNGs
    assert d / "index.html" in written
    return d / "index.html"


@pytest.fixture(scope="module")
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1280,900", "--force-device-scale-factor=1"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=options)
    yield driver
    driver.quit()


def state(driver) -> dict:
    return driver.execute_script("return window.player.state()")


def open_page(driver, page: Path, fragment: str = "") -> None:
    driver.get("about:blank")
    driver.get(page.as_uri() + fragment)
    for _ in range(400):  # up to 20 s on a busy machine
        if driver.execute_script("return !!(window.player && window.player.state().ready)"):
            time.sleep(0.15)  # the first animation frame draws
            return
        time.sleep(0.05)
    raise AssertionError(f"the page never got ready; console: {driver.get_log('browser')}")


def canvas_pixels(driver) -> np.ndarray:
    """The canvas as the browser drew it: RGB array from its PNG (toDataURL)."""
    from matplotlib.image import imread

    url = driver.execute_script("return document.getElementById('view').toDataURL('image/png')")
    return imread(io.BytesIO(base64.b64decode(url.split(",", 1)[1])), format="png")[..., :3]


def figure_mask(px: np.ndarray) -> np.ndarray:
    """Pixels of the figures: saturated colours (the grid, the sky and the shadows are grey)."""
    return (px.max(axis=2) - px.min(axis=2)) > 0.25


def severe(driver) -> list:
    return [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def test_the_page_opens_without_errors_and_draws(browser, pages):
    open_page(browser, pages["page"], "#t=0.3")
    assert severe(browser) == []
    s = state(browser)
    assert s["time_s"] == pytest.approx(0.3) and not s["playing"]
    assert s["visible"] == [0, 1, 2]
    px = canvas_pixels(browser)
    assert px.shape[0] > 200 and px.shape[1] > 400
    assert float(px.std()) > 0.02  # not one colour
    assert figure_mask(px).sum() > 500  # three coloured figures


def test_two_times_show_different_figures(browser, pages):
    open_page(browser, pages["page"], "#t=0.3")
    early = figure_mask(canvas_pixels(browser))
    open_page(browser, pages["page"], "#t=1.5")
    late = figure_mask(canvas_pixels(browser))
    assert state(browser)["time_s"] == pytest.approx(1.5)
    changed = np.logical_xor(early, late).sum()
    assert changed > 0.3 * max(early.sum(), late.sum()), (changed, early.sum(), late.sum())
    assert severe(browser) == []


def test_the_strips_show_the_sidecars_landmarks(browser, pages):
    open_page(browser, pages["page"])
    lm = pages["sidecar"]["landmarks"]
    for clip, who in ((0, 0), (1, 1)):
        marks = browser.find_elements(By.CSS_SELECTOR, f'.strip[data-clip="{clip}"] .mark')
        used = browser.find_elements(By.CSS_SELECTOR, f'.strip[data-clip="{clip}"] .mark.landmark')
        rejected = browser.find_elements(By.CSS_SELECTOR, f'.strip[data-clip="{clip}"] .mark.rejected')
        assert len(marks) == lm["found"][who] + lm["rejected"][who]
        assert len(used) == lm["landmarks"] == len(lm["a_frames"])
        assert len(rejected) == lm["rejected"][who]
        assert all(m.is_displayed() for m in marks)
    assert state(browser)["n_landmark_markers"][:2] == [lm["found"][0] + lm["rejected"][0],
                                                       lm["found"][1] + lm["rejected"][1]]
    # the warp plot has one point per landmark pair and a cursor
    assert len(browser.find_elements(By.CSS_SELECTOR, "#warp circle.pair")) == lm["landmarks"]


def test_play_button_advances_time_and_the_fragment_follows(browser, pages):
    open_page(browser, pages["page"], "#t=0.5")
    play = browser.find_element(By.ID, "play")
    assert play.text == "Play"
    play.click()
    time.sleep(0.6)
    s = state(browser)
    assert s["playing"] and s["time_s"] > 0.6
    assert "play" in browser.execute_script("return location.hash")
    play.click()
    s = state(browser)
    assert not s["playing"]
    frag = browser.execute_script("return location.hash")
    assert frag == f"#t={s['time_s']:.3f}"
    shown = browser.find_element(By.ID, "time").text
    assert shown.startswith(f"{s['time_s']:.3f} s")
    assert severe(browser) == []


def test_the_scrubber_and_the_arrow_keys_change_the_shown_time(browser, pages):
    open_page(browser, pages["page"], "#t=0.2")
    before = browser.find_element(By.ID, "time").text
    scrub = browser.find_element(By.ID, "scrub")
    w = scrub.size["width"]
    ActionChains(browser).move_to_element_with_offset(scrub, int(w * 0.3), 0).click().perform()
    s = state(browser)
    assert s["time_s"] > 2.0  # 80 % of a 4 s timeline
    assert browser.find_element(By.ID, "time").text != before
    assert browser.execute_script("return location.hash") == f"#t={s['time_s']:.3f}"
    browser.find_element(By.TAG_NAME, "body").send_keys(Keys.ARROW_LEFT)
    s2 = state(browser)
    assert s2["time_s"] < s["time_s"] and s["time_s"] - s2["time_s"] < 0.05  # one frame back (60 fps)
    assert browser.execute_script("return location.hash") == f"#t={s2['time_s']:.3f}"


def test_fragment_plays_and_focuses(browser, pages):
    open_page(browser, pages["page"], "#t=1.25&play")
    time.sleep(0.3)
    s = state(browser)
    assert s["playing"] and s["time_s"] > 1.25
    open_page(browser, pages["page"], "#clip=2&t=1")
    s = state(browser)
    assert s["visible"] == [2] and s["focus"] == 2 and not s["playing"]
    assert not browser.find_element(By.CSS_SELECTOR, '.strip[data-clip="0"]').is_displayed()
    browser.find_element(By.TAG_NAME, "body").send_keys(Keys.ARROW_RIGHT)
    assert browser.execute_script("return location.hash") == f"#t={state(browser)['time_s']:.3f}&clip=2"
    browser.find_element(By.ID, "layout").click()
    assert state(browser)["layout"] == "overlay"
    browser.find_element(By.ID, "follow").click()
    assert state(browser)["follow"] is False
    assert severe(browser) == []


def test_the_browser_decodes_the_forward_kinematics(browser, pages):
    open_page(browser, pages["page"])
    a = read_bvh(pages["a"])
    p = forward_kinematics(a).positions * 0.01  # the sample clips are in centimetres, Y up
    names = browser.execute_script("return JSON.parse(document.getElementById('player-data').textContent)"
                                   ".clips[0].point_names")
    for f in (0, 57, a.n_frames - 1):
        for k in (0, names.index("LeftFoot"), names.index("Head")):
            got = browser.execute_script(f"return window.player.point(0, {k}, {f})")
            want = p[f, a.skeleton.index(names[k])].astype(np.float32)
            np.testing.assert_array_equal(np.asarray(got, dtype=np.float32), want)


def test_compare_page_shows_the_current_method_and_switches_on_a_row_click(browser, compare_page):
    open_page(browser, compare_page)
    assert severe(browser) == []
    s = state(browser)
    # A, B, linear 0.5, elastic-landmarks 0.5: the page opens on A, B and elastic-landmarks at tau 0.5
    assert s["visible"] == [0, 1, 3] and s["current"] == 3
    rows = browser.find_elements(By.CSS_SELECTOR, "#metrics tr.row")
    assert [r.get_attribute("data-method") for r in rows] == ["A", "B", "linear", "elastic-landmarks"]
    current = browser.find_elements(By.CSS_SELECTOR, "#metrics tr.current")
    assert len(current) == 1 and current[0].get_attribute("data-method") == "elastic-landmarks"
    assert browser.find_element(By.CSS_SELECTOR, "#warp").is_displayed()
    rows[2].click()
    s = state(browser)
    assert s["visible"] == [0, 1, 2] and s["current"] == 2
    assert browser.find_element(By.CSS_SELECTOR, "#metrics tr.current").get_attribute("data-method") == "linear"
    assert "identity" in browser.find_element(By.CSS_SELECTOR, "#warp").text  # linear has no warp
    assert figure_mask(canvas_pixels(browser)).sum() > 500
    assert severe(browser) == []


def test_the_compare_pages_url_records_the_chosen_result(browser, compare_page):
    """Issue #26: a clicked row is written to the fragment (``&result=``), and a link with it opens on that result."""
    open_page(browser, compare_page)
    browser.find_elements(By.CSS_SELECTOR, "#metrics tr.row")[2].click()  # linear, clip 2
    frag = browser.execute_script("return location.hash")
    assert "result=2" in frag and frag.startswith("#t=")
    open_page(browser, compare_page, "#t=0.4&result=2")
    s = state(browser)
    assert s["current"] == 2 and s["visible"] == [0, 1, 2] and abs(s["time_s"] - 0.4) < 1e-6
    assert severe(browser) == []
