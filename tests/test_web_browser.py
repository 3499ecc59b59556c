"""The canopy editor in a real headless Chromium (Debian's ``chromium`` and ``chromium-driver``,
driven by selenium) against a real ``vinespray edit`` process.

Set ``VINESPRAY_SCREENSHOT=1`` to refresh the README's screenshot ``docs/img/editor.png``.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx2
import pytest

from vinespray.row.io import load_row, save_row
from vinespray.row.model import Row, make_segment
from web_fixtures import SRC, write_png, write_row_scan

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path(shutil.which("chromedriver") or "/usr/bin/chromedriver")

pytestmark = pytest.mark.skipif(
    not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
    reason="needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)",
)

#: the view the tests set: world (x, z) = (-0.5, -0.2) m at the stage's bottom-left, 200 px/m
X0, Z0, PPM = -0.5, -0.2, 200


@pytest.fixture(scope="module")
def driver(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    profile = tmp_path_factory.mktemp("chromium-profile")
    for arg in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--window-size=1400,1000",
        "--force-device-scale-factor=1",
        f"--user-data-dir={profile}",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    drv.set_page_load_timeout(30)
    try:
        yield drv
    finally:
        drv.quit()


@contextlib.contextmanager
def editor(folder: Path, *args: str) -> Iterator[str]:
    """A real ``vinespray edit ARGS --no-browser`` in ``folder``; yields the URL it printed."""
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen(
        [sys.executable, "-m", "vinespray.cli", "edit", *args, "--no-browser"],
        cwd=folder,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/\?token=\S+", url), url
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def wait_for(check: Callable[[], Any], *, timeout: float = 10.0, what: str = "") -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what or check}")
        time.sleep(0.05)


def settled(drv: Any) -> None:
    """Wait until the page has no request in flight (validation, reference)."""
    time.sleep(0.2)  # a drag's throttled validation starts within 120 ms
    wait_for(lambda: drv.execute_script("return document.body.dataset.busy") == "0", what="idle")


def open_page(drv: Any, url: str) -> None:
    # leave the previous test's page without its "unsaved changes" question
    drv.execute_script("if (window.editor) window.editor.state.modified = false;")
    drv.get(url)
    wait_for(lambda: drv.execute_script("return document.body.dataset.ready") == "1", what="page")
    settled(drv)


def screen(drv: Any, x: float, z: float) -> tuple[int, int]:
    """Viewport pixel of the world point (x, z) [m] under the test view, computed here (not by
    the page): x right from the stage's left edge, z up from its bottom."""
    left, top, height = drv.execute_script(
        "const r = document.getElementById('stage').getBoundingClientRect();"
        "return [r.left, r.top, document.getElementById('stage').clientHeight];"
    )
    px, py = left + (x - X0) * PPM, top + height - (z - Z0) * PPM
    assert abs(px - round(px)) < 1e-6 and abs(py - round(py)) < 1e-6, (px, py)
    return round(px), round(py)


def pointer(drv: Any) -> Any:
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    return ActionBuilder(drv)


def click_at(drv: Any, x: float, z: float) -> None:
    actions = pointer(drv)
    actions.pointer_action.move_to_location(*screen(drv, x, z)).click()
    actions.perform()


def drag(drv: Any, start: tuple[float, float], end: tuple[float, float]) -> None:
    actions = pointer(drv)
    p = actions.pointer_action
    p.move_to_location(*screen(drv, *start)).pointer_down()
    sx, sy = screen(drv, *start)
    ex, ey = screen(drv, *end)
    for k in range(1, 6):  # a few steps, as a hand would
        p.move_to_location(round(sx + (ex - sx) * k / 5), round(sy + (ey - sy) * k / 5))
    p.pointer_up()
    actions.perform()


def row_in_page(drv: Any) -> dict[str, Any]:
    data: dict[str, Any] = drv.execute_script("return window.editor.state.row")
    return data


def type_into(drv: Any, element_id: str, text: str) -> None:
    from selenium.webdriver.common.keys import Keys

    field = drv.find_element("id", element_id)
    field.click()
    field.send_keys(Keys.CONTROL, "a")
    field.send_keys(Keys.BACKSPACE, text, Keys.TAB)


def no_console_errors(drv: Any) -> None:
    # a 422 is the page asking whether a row is valid; anything else is a bug
    errors = [
        e
        for e in drv.get_log("browser")
        if e["level"] == "SEVERE"
        and not (e["source"] == "network" and "status of 422" in e["message"])
    ]
    assert not errors, errors


def test_draw_drag_undo_type_save_and_an_invalid_edit(driver: Any, tmp_path: Path) -> None:
    folder = tmp_path / "work"
    folder.mkdir()
    with editor(folder) as url:
        open_page(driver, url)
        assert row_in_page(driver) == {"name": "", "segments": []}
        assert not driver.find_element("id", "save").is_enabled()  # empty: nothing to save
        driver.execute_script(f"window.editor.setView({X0}, {Z0}, {PPM})")

        # draw a vine: the top, then the bottom of the foliage at three posts, Enter
        driver.find_element("id", "draw").click()
        posts = [(0.5, 1.2, 0.4), (1.0, 1.3, 0.45), (1.5, 1.1, 0.4)]
        for x, upper, lower in posts:
            click_at(driver, x, upper)
            click_at(driver, x, lower)
        driver.find_element("id", "draw").click()  # finishes the vine
        settled(driver)
        assert row_in_page(driver)["segments"] == [
            {"x": [0.5, 1.0, 1.5], "lower": [0.4, 0.45, 0.4], "upper": [1.2, 1.3, 1.1]}
        ]
        assert driver.find_element("id", "validity").text.startswith("Valid")
        assert driver.find_element("id", "row-time").text.endswith(" s")
        assert driver.execute_script("return document.querySelectorAll('.ref.on').length") > 0

        # drag the middle post's top up 10 cm, then undo it
        drag(driver, (1.0, 1.3), (1.0, 1.4))
        settled(driver)
        assert row_in_page(driver)["segments"][0]["upper"] == [1.2, 1.4, 1.1]
        driver.find_element("id", "undo").click()
        settled(driver)
        assert row_in_page(driver)["segments"][0]["upper"] == [1.2, 1.3, 1.1]

        # type exact values: the last post's x and the row's name
        type_into(driver, "pt-2-x", "1.55")
        type_into(driver, "row-name", "drawn-row")
        settled(driver)

        type_into(driver, "save-path", "drawn.yaml")
        driver.find_element("id", "save").click()
        wait_for(
            lambda: driver.find_element("id", "statusbar").text == "Saved drawn.yaml.", what="save"
        )
        expected = Row(
            segments=(make_segment([0.5, 1.0, 1.55], [0.4, 0.45, 0.4], [1.2, 1.3, 1.1]),),
            name="drawn-row",
        )
        assert load_row(folder / "drawn.yaml") == expected
        save_row(expected, tmp_path / "expected.yaml")
        assert (folder / "drawn.yaml").read_bytes() == (tmp_path / "expected.yaml").read_bytes()

        # an invalid edit: the validate message next to the offending point, no saving
        settled(driver)
        type_into(driver, "pt-0-upper", "0.3")
        settled(driver)
        bubble = driver.find_element("id", "error-bubble")
        message = "drawn.yaml: segments[0].upper[0] = 0.3: must be greater than lower = 0.4"
        assert bubble.text == message
        assert driver.find_element("id", "validity").text == message
        hx, hy = screen(driver, 0.5, 0.3)
        box = bubble.rect
        assert abs(box["x"] - hx) < 40 and abs(box["y"] - hy) < 40, (box, hx, hy)
        assert driver.execute_script("return document.querySelectorAll('.handle.bad').length") == 1
        assert not driver.find_element("id", "save").is_enabled()

        # the API of the same server: refused without the token, outside the folder, invalid
        base, token = url.split("/?token=")
        assert httpx2.post(f"{base}/api/save", json={}, timeout=5).status_code == 401
        auth = {"Authorization": f"Bearer {token}"}
        res = httpx2.post(f"{base}/api/save", json={"path": "../out.yaml"}, headers=auth, timeout=5)
        assert res.status_code == 403
        assert not (tmp_path / "out.yaml").exists()
        res = httpx2.post(f"{base}/api/save", json={}, headers=auth, timeout=5)
        assert res.status_code == 422 and message in res.json()["error"]
        assert load_row(folder / "drawn.yaml") == expected
        no_console_errors(driver)


def test_a_file_with_a_broken_point_opens_to_be_fixed(driver: Any, tmp_path: Path) -> None:
    # an operator's file with a lower boundary above the upper: shown with the message at the
    # point, fixed by typing, saved (the editor refused to start on it)
    folder = tmp_path / "work"
    folder.mkdir()
    bad = "segments:\n  - {x: [0.5, 1.0, 1.5], lower: [0.4, 0.45, 0.4], upper: [1.2, 0.3, 1.1]}\n"
    (folder / "broken.yaml").write_text(bad, encoding="utf-8")
    with editor(folder, "broken.yaml") as url:
        open_page(driver, url)
        assert row_in_page(driver)["segments"][0]["upper"] == [1.2, 0.3, 1.1]
        message = "broken.yaml: segments[0].upper[1] = 0.3: must be greater than lower = 0.45"
        assert driver.find_element("id", "validity").text == message
        assert driver.find_element("id", "error-bubble").text == message
        assert not driver.find_element("id", "save").is_enabled()
        type_into(driver, "pt-1-upper", "1.3")
        settled(driver)
        assert driver.find_element("id", "validity").text.startswith("Valid")
        driver.find_element("id", "save").click()
        wait_for(
            lambda: driver.find_element("id", "statusbar").text == "Saved broken.yaml.",
            what="save",
        )
        assert load_row(folder / "broken.yaml").segments[0].upper.tolist() == [1.2, 1.3, 1.1]
        no_console_errors(driver)


def test_simulate_shows_the_figures(driver: Any, tmp_path: Path) -> None:
    folder = tmp_path / "work"
    folder.mkdir()
    shutil.copy(DATA / "short_row.yaml", folder / "short_row.yaml")
    with editor(folder, "short_row.yaml") as url:
        open_page(driver, url)
        assert driver.find_element("id", "file-name").text == "short_row.yaml"
        # select the first vine (its table shows) and simulate
        driver.execute_script(f"window.editor.setView({X0}, {Z0}, {PPM})")
        click_at(driver, 0.8, 0.9)
        wait_for(lambda: driver.find_elements("id", "pt-1-upper"), what="the vine's table")
        assert driver.find_element("id", "pt-1-upper").get_attribute("value") == "1.3"
        driver.execute_script("window.editor.fit()")
        driver.find_element("id", "simulate").click()
        wait_for(
            lambda: driver.execute_script(
                "const imgs = Array.from(document.querySelectorAll('#figures img'));"
                "return imgs.length >= 5 && imgs.every((i) => i.complete && i.naturalWidth > 0);"
            ),
            timeout=180,
            what="the run's figures",
        )
        assert driver.find_element("id", "sim-state").text == "Run 1 done."
        metrics = driver.find_element("id", "metrics").text
        assert "finished yes" in metrics and "coverage" in metrics
        names = driver.execute_script(
            "return Array.from(document.querySelectorAll('#figures figcaption'))"
            ".map((c) => c.textContent)"
        )
        assert "tracking_reference.png" in names and "dose.png" in names
        driver.execute_script("window.scrollTo(0, 0)")
        size = driver.get_window_size()
        driver.set_window_size(1400, 1200)  # the editor and the first row of figures
        settled(driver)
        shot = tmp_path / "editor.png"
        driver.save_screenshot(str(shot))
        driver.set_window_size(size["width"], size["height"])
        if os.environ.get("VINESPRAY_SCREENSHOT") == "1":
            shutil.copy(shot, ROOT / "docs" / "img" / "editor.png")
        no_console_errors(driver)


def test_photo_scale_and_ground_from_three_clicks(driver: Any, tmp_path: Path) -> None:
    folder = tmp_path / "work"
    folder.mkdir()
    write_png(folder / "row.png", 1000, 500)
    with editor(folder, "--image", "row.png") as url:
        open_page(driver, url)
        driver.execute_script("localStorage.clear()")
        state = "return window.editor.state.place"
        # before calibration: 5 m across the photo (5 mm per pixel), its bottom on the ground
        assert driver.execute_script(state) == {"s": 0.005, "xLeft": 0, "zTop": 2.5}
        driver.execute_script(f"window.editor.setView({X0}, {Z0}, {PPM})")
        r, g, b = driver.execute_script(
            "const p = window.editor.toScreen(1.0, 1.0);"
            "return Array.from(document.getElementById('background').getContext('2d')"
            ".getImageData(p[0], p[1], 1, 1).data.slice(0, 3));"
        )
        assert g > r and g > b, (r, g, b)  # the photo is drawn under the row
        type_into(driver, "calib-distance", "0.5")
        type_into(driver, "calib-x", "0.3")
        driver.find_element("id", "calibrate").click()
        click_at(driver, 1.0, 2.0)  # photo pixel (200, 100)
        click_at(driver, 2.0, 2.0)  # photo pixel (400, 100): 200 px are 0.5 m
        click_at(driver, 1.5, 0.5)  # the ground, photo row 400
        place = driver.execute_script(state)
        assert place["s"] == pytest.approx(0.0025)
        assert place["xLeft"] == pytest.approx(0.3 - 200 * 0.0025)
        assert place["zTop"] == pytest.approx(400 * 0.0025)
        assert "2.50 mm per pixel" in driver.find_element("id", "calib-state").text
        no_console_errors(driver)


def test_scan_side_view_and_detected_row(driver: Any, tmp_path: Path) -> None:
    try:
        import vinespray.perception  # noqa: F401
    except ImportError:
        pytest.skip("vinespray.perception is not importable yet (the scan helper's branch)")
    folder = tmp_path / "work"
    folder.mkdir()
    write_row_scan(folder / "scan.ply")
    with editor(folder, "--scan", "scan.ply") as url:
        open_page(driver, url)
        state = driver.execute_script(
            "const s = window.editor.state;"
            "return [s.background.kind, s.background.points.x.length, s.row.segments.length,"
            " document.querySelectorAll('polygon.detected').length];"
        )
        kind, n_points, n_vines, n_detected = state
        assert kind == "scan" and n_points > 10_000
        assert n_vines == n_detected >= 1  # the detected row is the one edited
        assert driver.find_element("id", "validity").text.startswith("Valid")
        no_console_errors(driver)


@contextlib.contextmanager
def served(app: Any, token: str) -> Iterator[str]:
    """``app`` on uvicorn in a thread of this process; yields the page's URL."""
    import socket
    import threading

    import uvicorn

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, what="uvicorn")
        yield f"http://127.0.0.1:{sock.getsockname()[1]}/?token={token}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        sock.close()


def test_scan_points_and_detected_boundaries_are_drawn(driver: Any, tmp_path: Path) -> None:
    """The page's side of a scan background, from a Background built here (no perception)."""
    import numpy as np

    from vinespray.web.app import create_app
    from vinespray.web.background import Background
    from vinespray.web.session import EditorSession

    detected = load_row(DATA / "short_row.yaml")
    rng = np.random.default_rng(3)
    x, z = rng.uniform(0.3, 1.3, 3000), rng.uniform(0.55, 1.1, 3000)
    back = Background(
        kind="scan", x=tuple(x.tolist()), z=tuple(z.tolist()), detected=detected, name="s.ply"
    )
    session = EditorSession(tmp_path, row=detected)
    app = create_app(session, token="t0ken", runs_dir=tmp_path / "runs", background=back)
    with served(app, "t0ken") as url:
        open_page(driver, url)
        assert (
            driver.execute_script("return document.querySelectorAll('polygon.detected').length")
            == 2
        )
        driver.execute_script(f"window.editor.setView({X0}, {Z0}, {PPM})")
        # the points are drawn where they are: dark pixels inside the scanned box, none outside
        count = (
            "const [x0, z0, x1, z1] = arguments; const c = document.getElementById('background');"
            "const a = window.editor.toScreen(x0, z1), b = window.editor.toScreen(x1, z0);"
            "const d = c.getContext('2d').getImageData(a[0], a[1], b[0] - a[0], b[1] - a[1]).data;"
            "let n = 0; for (let k = 3; k < d.length; k += 4) if (d[k] > 0) n++; return n;"
        )
        assert driver.execute_script(count, 0.35, 0.6, 1.25, 1.05) > 1000
        assert driver.execute_script(count, 1.5, 0.2, 2.5, 0.5) == 0
        no_console_errors(driver)
