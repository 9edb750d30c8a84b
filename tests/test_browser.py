"""A real headless Chromium drives the app: sliders, 3D canvas, camera image, k1, reset."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest
from app_helpers import running_demo, wait_for

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = Path(__file__).parent / "artifacts"
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync"]
SLIDERS = ("d", "θ0", "k1", "k2", "Vd")
TIMEOUT_MS = 40_000

pytestmark = pytest.mark.browser


@pytest.fixture
def demo():
    with running_demo() as d:
        yield d


def _need_chromium() -> None:
    if Path(CHROMIUM).exists():
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"{CHROMIUM} is missing and CI=true: install Debian's chromium")
    pytest.skip(f"{CHROMIUM} is missing (apt-get install -y chromium)")


@pytest.fixture
def page(demo):
    _need_chromium()
    sync_api = pytest.importorskip("playwright.sync_api")
    profile = tempfile.mkdtemp(prefix="visservo-chromium-")
    with sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, args=LAUNCH_ARGS, headless=True,
            viewport={"width": 1400, "height": 900})
        pg = ctx.new_page()
        pg.set_default_timeout(TIMEOUT_MS)
        pg.goto(f"http://127.0.0.1:{demo.port}/")
        yield pg
        ctx.close()
    shutil.rmtree(profile, ignore_errors=True)


def _slider_thumb(page, label: str):
    lab = page.locator("label", has_text=label).filter(
        has=page.locator(f"text='{label}'")).first
    lab_id = lab.get_attribute("for")
    return page.locator(f"[id='{lab_id}'] [role='slider']")


def _camera_src(page) -> str:
    return page.evaluate("""() => {
        const im = [...document.querySelectorAll('img')].find(i => i.naturalWidth >= 320);
        return im ? im.src : '';
    }""")


def test_browser_drives_the_running_app(demo, page):
    t_start = time.perf_counter()
    for label in SLIDERS:
        page.get_by_text(label, exact=True).first.wait_for(state="visible")
    page.wait_for_function(
        "() => (window.__viserTestpoints?.rendererInfo?.render?.frame ?? 0) > 0",
        timeout=TIMEOUT_MS)
    for label in SLIDERS:
        assert _slider_thumb(page, label).count() == 1, label

    # the camera image is live: its data URL / blob changes
    page.wait_for_function("() => [...document.querySelectorAll('img')]"
                           ".some(i => i.naturalWidth >= 320)", timeout=TIMEOUT_MS)
    first = _camera_src(page)
    assert wait_for(lambda: _camera_src(page) not in ("", first), timeout=20)

    # k1 from the browser reaches the controller running on the server
    k1 = demo.sim.config.controller.k1
    thumb = _slider_thumb(page, "k1")
    thumb.focus()
    thumb.press("ArrowRight")
    assert wait_for(lambda: demo.sim.config.controller.k1 == pytest.approx(k1 + 0.1), timeout=15)

    # reset from the browser: simulated time goes back
    assert wait_for(lambda: demo.sim.snapshot.t > 1.0, timeout=20)
    t_before = demo.sim.snapshot.t
    page.get_by_role("button", name="reset").click()
    assert wait_for(lambda: demo.sim.snapshot.t < min(1.0, t_before), timeout=15, every=0.005)

    # let the scene and plots fill a little, then keep a picture for a human to judge
    wait_for(lambda: demo.sim.snapshot.t > 6.0, timeout=20)
    close = page.locator(".mantine-Notification-root button")
    if close.count():
        close.first.click()
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "browser.png"))
    assert time.perf_counter() - t_start < 90

    # teach: the keyboard drives the robot through viser's hotkeys (W faster, D right)
    page.get_by_text("teach and repeat", exact=True).first.click()
    page.get_by_role("checkbox", name="teach mode (drive by hand)").check()
    assert wait_for(lambda: demo.sim.snapshot.teach is not None, timeout=15)
    page.mouse.click(700, 450)  # the 3D view has the focus, as when a user looks at it
    page.keyboard.press("w")
    page.keyboard.press("w")
    page.keyboard.press("d")
    assert wait_for(lambda: demo.sim.snapshot.teach.nu == pytest.approx(0.1), timeout=15)
    assert wait_for(lambda: demo.sim.snapshot.teach.omega == pytest.approx(-0.25), timeout=15)
    page.get_by_role("button", name="■").click()
    assert wait_for(lambda: demo.sim.snapshot.teach.nu == 0.0, timeout=15)
    page.screenshot(path=str(ARTIFACTS / "browser_teach.png"))
