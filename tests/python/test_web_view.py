"""The live web view in a real browser: `hyperpatrol run --web` beside the simulator, opened
in headless Chromium (Debian's chromium and chromium-driver, installed by scripts/test.sh),
driven with selenium.

The page must list every vehicle with its state and station, its numbers must be the flight
log's within one update period, the picture must not be blank (the canvas pixels are counted,
and a screenshot is kept in the test's directory), a pause from the page with the token must
pause the vehicle (Paused rows in its flight log), and without the token the page's controls
are off and the server refuses a control.
"""

import json
import os
import re
import shutil
import struct
import urllib.error
import urllib.request
import zlib
from pathlib import Path

import pytest

from conftest import wait_for
from daemon_fixtures import MISSIONS, SPEEDUP, read_flight_log, run_hyperpatrol

MISSION = MISSIONS / "ring3.toml"
IDS = (1, 2, 3)
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

if not (CHROMIUM and CHROMEDRIVER):
    if os.environ.get("CI") == "true":
        raise RuntimeError("chromium and chromium-driver are missing: scripts/test.sh installs them")
    pytest.skip("no chromium / chromedriver (scripts/test.sh installs them)", allow_module_level=True)

webdriver = pytest.importorskip("selenium.webdriver")
from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402


def browser():
    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1280,900", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)


def web_url(daemon):
    """The `web http://ADDR/#token=...` line the daemon prints at start."""
    for line in daemon.lines:
        m = re.match(r"^web (http://\S+)$", line)
        if m:
            return m.group(1)
    raise AssertionError(f"no web line in {daemon.lines}")


def api(url, path, body=None, token=None):
    """(HTTP status, JSON) of a request to the view's server."""
    base = url.split("#", 1)[0].rstrip("/")
    req = urllib.request.Request(base + path, data=None if body is None else json.dumps(body).encode())
    if body is not None:
        req.add_header("Content-Type", "application/json")
    if token is not None:
        req.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"{}")


def png_pixels(path):
    """(width, height, rows of RGB(A) bytes) of a non-interlaced 8-bit PNG (what Chromium
    writes), decoded with zlib alone."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        chunk = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", chunk[:10])
            assert depth == 8 and ctype in (2, 6), (depth, ctype)
            bpp = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += chunk
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = w * bpp
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, bpp, rows


def coloured_share(path):
    """Share of the screenshot's pixels that are neither white-ish nor grey (vehicle colours,
    keep-outs, state highlights)."""
    w, h, bpp, rows = png_pixels(path)
    coloured = 0
    for row in rows:
        for x in range(0, w * bpp, bpp * 4):  # every 4th pixel
            r, g, b = row[x], row[x + 1], row[x + 2]
            if max(r, g, b) - min(r, g, b) > 60:
                coloured += 1
    return coloured / (h * (w // 4))


def rows_of(driver):
    """{id: {state, station, error, plan_time}} read from the page's vehicle table, all in
    one script call (so every number is from the same drawn snapshot)."""
    rows = driver.execute_script(
        """
        return Array.from(document.querySelectorAll('#vehicles tr[data-vehicle]')).map(tr => ({
          id: tr.dataset.vehicle, state: tr.dataset.state, station: tr.dataset.station,
          error: tr.dataset.error, progress: (tr.querySelector('.progress') || {}).textContent || ''
        }));
        """
    )
    out = {}
    for r in rows:
        m = re.match(r"\s*([\d.]+)", r["progress"])
        out[int(r["id"])] = {
            "state": r["state"],
            "station": int(r["station"]) if r["station"] not in (None, "") else None,
            "error": float(r["error"]) if r["error"] not in (None, "") else None,
            "plan_time": float(m.group(1)) if m else None,
        }
    return out


def canvas_ink(driver, selector):
    """Pixels of a canvas that are not background (drawn), counted in the page."""
    return driver.execute_script(
        """
        const c = document.querySelector(arguments[0]);
        if (!c || !c.width) return 0;
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 16) {
          if (d[i + 3] > 0 && (d[i] < 235 || d[i + 1] < 235 || d[i + 2] < 235)) n++;
        }
        return n;
        """,
        selector,
    )


def test_the_live_view_shows_the_fleet_as_the_flight_log_and_pauses_with_the_token(patrol, tmp_path):
    p = patrol(MISSION, vehicles=3, autostart=True, extra=["--web", "127.0.0.1:0"])
    url = web_url(p.daemon)
    token = url.split("#token=", 1)[1]
    assert re.fullmatch(r"[0-9a-f]{32}", token), url
    # The token is shown once on stdout, never in the log.
    assert token not in p.daemon.stderr()

    wait_for(
        lambda: (lambda s: s[0] == 200 and all(v["state"] == "Patrol" for v in s[1]["vehicles"]))(
            api(url, "/api/status")
        ),
        "every vehicle patrolling (api/status)",
    )
    # Each vehicle's frame loss, from the hub's sequence counts: none on loopback TCP.
    status = wait_for(
        lambda: (lambda s: s[1] if all(v["loss"] is not None for v in s[1]["vehicles"]) else None)(
            api(url, "/api/status")
        ),
        "every vehicle's loss counted",
    )
    assert all(v["loss"] == 0.0 for v in status["vehicles"]), status["vehicles"]
    d = browser()
    try:
        d.get(url)
        # The fragment's token is taken and removed from the address bar.
        wait_for(lambda: "#token" not in d.current_url, "the token out of the address bar")
        page = wait_for(
            lambda: (lambda r: r if set(r) == set(IDS) and all(
                v["state"] == "Patrol" and v["station"] is not None and v["error"] is not None
                for v in r.values()) else None)(rows_of(d)),
            "the page listing every vehicle patrolling, with station and error",
        )
        top, side = canvas_ink(d, "#top-view"), canvas_ink(d, "#side-view")
        assert top > 500 and side > 200, f"blank views: top {top}, side {side} drawn pixels"
        shot = tmp_path / "web-view.png"
        assert d.save_screenshot(str(shot))
        artifacts = Path(os.environ.get("HP_ARTIFACTS", tmp_path))
        artifacts.mkdir(parents=True, exist_ok=True)
        if artifacts != tmp_path:
            shutil.copy(shot, artifacts / "web-view.png")
        share = coloured_share(shot)
        assert share > 0.005, f"the screenshot is nearly blank ({share:.4f} coloured)"

        # Pause V1 from the page, with the token it took from the URL.
        d.find_element(By.CSS_SELECTOR, 'button[data-action="pause"][data-vehicle="1"]').click()
        wait_for(lambda: "accepted" in d.find_element(By.ID, "command-result").text,
                 "the page's pause answered accepted")
        wait_for(lambda: rows_of(d).get(1, {}).get("state", "").startswith("Paused"),
                 "V1 shown paused")

        # A page without the token: controls off; the server refuses a control outright.
        d.execute_script("sessionStorage.clear();")
        d.get(url.split("#", 1)[0])
        wait_for(lambda: len(rows_of(d)) == 3, "the read-only page listing the fleet")
        buttons = d.find_elements(By.CSS_SELECTOR, "button[data-action]")
        assert buttons and all(not b.is_enabled() for b in buttons), "controls on without a token"
        code, body = api(url, "/api/command", {"action": "continue", "vehicle": 1})
        assert code == 401, body
        code, body = api(url, "/api/command", {"action": "continue", "vehicle": 1}, token="0" * 32)
        assert code == 401 and body["error"] == "wrong token", body
        assert rows_of(d)[1]["state"].startswith("Paused")
    finally:
        d.quit()
    p.daemon.stop()

    # The page's numbers are the flight log's within one update period: a snapshot every
    # 0.2 s (wall) of a view the fleet loop hands over every 0.1 s, so what one snapshot shows
    # is at most 0.3 s old: 1.5 s of plan time at the tests' 5x, around the plan time shown.
    window = (0.2 + 0.1) * SPEEDUP
    for vid, shown in page.items():
        log = read_flight_log(p.log_dir / f"vehicle-{vid}.csv")
        near = [r for r in log
                if r["state"] == "Patrol" and abs(r["t"] - shown["plan_time"]) <= window + 0.05]
        assert near, f"V{vid}: no Patrol row near plan time {shown['plan_time']}"
        stations = {int(r["station"]) for r in near}
        assert shown["station"] in stations, (vid, shown, stations)
        errs = [r["err"] for r in near]
        assert min(errs) - 0.01 <= shown["error"] <= max(errs) + 0.01, (vid, shown, errs)
    paused = [r for r in read_flight_log(p.log_dir / "vehicle-1.csv") if r["state"].startswith("Paused")]
    assert paused, "no Paused row in V1's flight log"
    assert not any(r["state"].startswith("Paused")
                   for r in read_flight_log(p.log_dir / "vehicle-2.csv")), "V2 paused too"

    # The same flight as one page: `report --html`; hovering shows the flight log's row.
    r = run_hyperpatrol("report", p.log_dir, "--html", "--no-plots")
    assert r.returncode == 0, r.stderr
    html = p.log_dir / "report.html"
    assert f"html: {html}" in r.stdout
    row = paused[len(paused) // 2]
    d = browser()
    try:
        d.get(html.as_uri())
        wait_for(lambda: d.execute_script("return document.body.dataset.ready") == "1",
                 "the report page drawn")
        text = d.execute_script("return window.hpHoverAt(arguments[0]);", row["time_boot_ms"] / 1000)
        line = next(ln for ln in text.splitlines() if ln.startswith("V1"))
        assert "Paused" in line, line
        m = re.search(r"error ([\d.]+) m", line)
        assert m and abs(float(m.group(1)) - row["err"]) <= 0.05, (line, row["err"])
        assert canvas_ink(d, "#top-view") > 500 and canvas_ink(d, "#error-chart") > 500
    finally:
        d.quit()
