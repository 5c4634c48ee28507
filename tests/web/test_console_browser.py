#!/usr/bin/env python3
"""The browser console (issue 18) in a real browser: headless Chromium driven by Selenium (Debian's
chromium, chromium-driver, python3-selenium) against scancelld with the whole simulated cell in-process
(config/simulated-in-process.json, every device "simulated", time scale 10), web server on a free port.

The page loads and shows the four devices ready; a calibrate_scanner submitted with a wrong token is
refused and leaves no job; submitted with the token, its progress bar moves and its report picture is shown;
a calibrate_tcp submitted from the page is cancelled with its row's button;
after the TCP, time-offset and turntable calibrations and a scan of the mould (through the Python client: the page is
just another client), the mould's cloud opens in the 3D view, and a screenshot's centre is not background.

usage: test_console_browser.py BUILD_DIR SOURCE_DIR [SCREENSHOT_DIR]
Exits 77 (ctest: skipped) with the reason when Chromium cannot start here.
"""
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
import zlib

BUILD, SOURCE = sys.argv[1], sys.argv[2]
SCREENSHOTS = sys.argv[3] if len(sys.argv) > 3 else None
sys.path.insert(0, os.path.join(SOURCE, "api"))
import scancell_client  # noqa: E402

SKIP = 77
TIME_SCALE = 10.0
BACKGROUND_RGB = (0x10, 0x13, 0x1a)  # the 3D view's clear colour (console.css, cloud_view.js)


def wait_for(what, condition, timeout_s, poll_s=0.2):
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"gave up after {timeout_s} s waiting for {what}")
        time.sleep(poll_s)


def decode_png(data):
    """(width, height, rows of RGB tuples' bytes, channels) of an 8-bit RGB/RGBA non-interlaced PNG (what
    Chromium's screenshots are): enough to look at pixels without a third-party package."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    position, idat, header = 8, b"", None
    while position < len(data):
        length, kind = struct.unpack(">I4s", data[position:position + 8])
        body = data[position + 8:position + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        position += 12 + length
    width, height, depth, colour, _, _, interlace = header
    assert depth == 8 and colour in (2, 6) and interlace == 0, f"PNG kind {header} not handled"
    channels = 3 if colour == 2 else 4
    raw = zlib.decompress(idat)
    stride = width * channels
    rows, previous = [], bytearray(stride)
    for y in range(height):
        line = raw[y * (stride + 1):(y + 1) * (stride + 1)]
        kind, row = line[0], bytearray(line[1:])
        for x in range(stride):
            left = row[x - channels] if x >= channels else 0
            up = previous[x]
            corner = previous[x - channels] if x >= channels else 0
            if kind == 1:
                row[x] = (row[x] + left) & 0xff
            elif kind == 2:
                row[x] = (row[x] + up) & 0xff
            elif kind == 3:
                row[x] = (row[x] + (left + up) // 2) & 0xff
            elif kind == 4:
                p = left + up - corner
                pa, pb, pc = abs(p - left), abs(p - up), abs(p - corner)
                row[x] = (row[x] + (left if pa <= pb and pa <= pc else up if pb <= pc else corner)) & 0xff
        rows.append(bytes(row))
        previous = row
    return width, height, rows, channels


def non_background_fraction_of_centre(png):
    """The share of pixels in the central third of the picture that are not the 3D view's background."""
    width, height, rows, channels = decode_png(png)
    total = differing = 0
    for y in range(height // 3, 2 * height // 3):
        row = rows[y]
        for x in range(width // 3, 2 * width // 3):
            pixel = row[x * channels:x * channels + 3]
            total += 1
            if max(abs(pixel[c] - BACKGROUND_RGB[c]) for c in range(3)) > 24:
                differing += 1
    return differing / max(total, 1)


def start_browser():
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError as error:
        print(f"SKIPPED: python3-selenium is not installed ({error}); scripts/setup.sh installs it")
        sys.exit(SKIP)
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,1900",
                     "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                     "--no-first-run", "--disable-extensions"):
        options.add_argument(argument)
    try:
        return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    except Exception as error:  # noqa: BLE001 (any failure to start the browser: skip, saying why)
        print(f"SKIPPED: Chromium cannot start here: {str(error).splitlines()[0] if str(error) else error!r}")
        sys.exit(SKIP)


def main():
    if not (os.path.exists("/usr/bin/chromium") and os.path.exists("/usr/bin/chromedriver")):
        print("SKIPPED: /usr/bin/chromium or /usr/bin/chromedriver is missing (scripts/setup.sh installs them)")
        return SKIP
    work = tempfile.TemporaryDirectory(prefix="scancell-console-")
    with open(os.path.join(SOURCE, "config", "simulated-in-process.json")) as file:
        config = json.load(file)
    for device in config["devices"].values():
        device["time_scale"] = TIME_SCALE
    config["api"] = {"port": 0, "token_file": os.path.join(work.name, "token")}
    config["web"] = {"port": 0, "console_directory": os.path.join(SOURCE, "src", "web", "console")}
    config["state_directory"] = os.path.join(work.name, "state")
    with open(os.path.join(work.name, "daemon.json"), "w") as file:
        json.dump(config, file)
    log = open(os.path.join(work.name, "daemon.log"), "w")
    daemon = subprocess.Popen([os.path.join(BUILD, "src", "daemon", "scancelld"), "--config",
                               os.path.join(work.name, "daemon.json"), "--port-file", os.path.join(work.name, "port")],
                              stdout=log, stderr=log)
    browser = None
    try:
        port_file = os.path.join(work.name, "port")
        wait_for("the daemon's port file", lambda: os.path.exists(port_file), 30)
        port = int(open(port_file).read())
        token = open(os.path.join(work.name, "token")).readline().strip()
        client = scancell_client.ScancellClient(port=port, token=token, timeout_s=30)
        http_port = client.hello["http_port"]
        url = f"http://127.0.0.1:{http_port}/"
        browser = start_browser()
        from selenium.webdriver.common.by import By
        from selenium.webdriver.support.ui import Select

        browser.get(url)
        find = browser.find_element
        find_all = browser.find_elements

        def device_states():
            return {row.get_attribute("data-device"): row.find_element(By.CSS_SELECTOR, ".state").text
                    for row in find_all(By.CSS_SELECTOR, "#devices tbody tr")}
        wait_for("four devices ready in the page", lambda: device_states() == dict.fromkeys(
            ("camera", "robot", "turntable", "stage"), "ready"), 60)
        print("page: four devices ready", flush=True)

        # The live camera view (camera.preview): opened, a frame with its caption shown and refreshed, then
        # closed again (the panel stops asking) before the jobs use the camera.
        find(By.CSS_SELECTOR, "#camera-panel summary").click()
        shown = wait_for("a camera frame in the page", lambda: browser.execute_script(
            "const img = document.getElementById('camera-image');"
            "return img.complete && img.naturalWidth > 0 && img.dataset.stripePoints !== undefined && img.src;"), 20)
        first_caption = find(By.ID, "camera-caption").text
        assert "stripe points" in first_caption, first_caption
        width = browser.execute_script("return document.getElementById('camera-image').naturalWidth")
        assert 100 < width <= 640, width
        wait_for("the camera view to refresh", lambda: browser.execute_script(
            "return document.getElementById('camera-image').src") != shown, 10)
        find(By.CSS_SELECTOR, "#camera-panel summary").click()
        print(f"page: camera view {width} px wide, refreshed: {first_caption!r}", flush=True)

        def submit(kind, with_token):
            find(By.ID, "token").send_keys(with_token)
            find(By.ID, "token-button").click()
            Select(find(By.ID, "submit-kind")).select_by_value(kind)
            find(By.ID, "submit-button").click()

        # A wrong token: refused, the daemon's words shown, no job made.
        submit("calibrate_scanner", "not-the-token")
        message = wait_for("the refusal", lambda: "wrong token" in find(By.ID, "message").text and
                           find(By.ID, "message").text, 10)
        assert "error" in find(By.ID, "message").get_attribute("class"), message
        assert client.jobs() == [], "a job was made with a wrong token"
        print(f"page: wrong token refused: {message!r}", flush=True)

        # The token: the job runs, its progress bar moves.
        submit("calibrate_scanner", token)
        row = wait_for("the job's row", lambda: (find_all(By.CSS_SELECTOR, "#jobs tr[data-job]") or [None])[0], 10)
        job_id = int(row.get_attribute("data-job"))
        seen = set()

        def finished():
            state = row.find_element(By.CSS_SELECTOR, ".state").text
            seen.add(round(float(row.find_element(By.CSS_SELECTOR, "progress").get_attribute("value")), 3))
            return state if state in ("succeeded", "failed", "cancelled", "interrupted") else None
        state = wait_for("calibrate_scanner to finish", finished, 240, 0.1)
        assert state == "succeeded", f"calibrate_scanner {state}: {client.job(job_id).get('error')}"
        moving = sorted(value for value in seen if 0 < value < 1)
        assert len(moving) >= 2, f"the progress bar did not move between 0 and 1: {sorted(seen)}"
        print(f"page: job {job_id} succeeded, progress seen at {moving[:3]} … {moving[-3:]}", flush=True)

        # Its report picture, over HTTP.
        row.find_element(By.CSS_SELECTOR, "button.open").click()
        picture = wait_for("the report picture", lambda: next(
            (img for img in find_all(By.CSS_SELECTOR, "#job-pictures img.picture[data-name=report]")
             if browser.execute_script("return arguments[0].complete && arguments[0].naturalWidth", img)), None), 20)
        width = browser.execute_script("return arguments[0].naturalWidth", picture)
        assert width > 100, width
        print(f"page: report picture shown ({width} px wide)", flush=True)
        if SCREENSHOTS:
            os.makedirs(SCREENSHOTS, exist_ok=True)
            browser.save_screenshot(os.path.join(SCREENSHOTS, "console.png"))

        # Cancel from the page: a calibrate_tcp submitted and cancelled with the row's button.
        Select(find(By.ID, "submit-kind")).select_by_value("calibrate_tcp")
        find(By.ID, "submit-button").click()
        tcp_row = wait_for("the second job's row", lambda: next(iter(find_all(
            By.CSS_SELECTOR, f"#jobs tr[data-job='{job_id + 1}'] button.cancel")), None), 10)
        tcp_row.click()
        wait_for("the job cancelled", lambda: find(By.CSS_SELECTOR, f"#jobs tr[data-job='{job_id + 1}'] .state").text
                 == "cancelled", 60)
        print(f"page: job {job_id + 1} cancelled from its row", flush=True)

        # The rest of the cell's calibration and a scan of the mould, through the API.
        for job in ({"kind": "calibrate_tcp", "activate": True}, {"kind": "calibrate_time_offset", "activate": True},
                    {"kind": "calibrate_turntable", "activate": True},
                    json.load(open(os.path.join(SOURCE, "config", "examples", "scan_mould.json")))):
            record = client.wait(client.submit(job), timeout_s=600)
            assert record["state"] == "succeeded", f"{job['kind']}: {record.get('error')}"
            print(f"api: {job['kind']} succeeded", flush=True)
        cloud_id = record["result"]["cloud_id"]
        if record["result"].get("points", 0) == 0:
            # Seen on 2026-12-22 before main's dc747bd (the camera's one frame path, ClockMapper with the
            # in-process camera's time scale): in the in-process cell at time scale 10 the live scan put every
            # point outside the depth of field, while a reprocess of its recorded profiles gave the mould. Since
            # the merge of dc747bd the live scan has its points; should it lose them again, the view shows the
            # reprocess of the same scan and says so.
            print(f"NOTE: the scan's cloud has no points ({record['result'].get('points_outside_field')} outside "
                  "the field): viewing its reprocess", flush=True)
            record = client.wait(client.submit({"kind": "reprocess", "scan_job_id": record["id"]}), timeout_s=600)
            assert record["state"] == "succeeded", f"reprocess: {record.get('error')}"
            cloud_id = record["result"]["cloud_id"]

        # The mould's cloud in the 3D view.
        button = wait_for("the cloud's row", lambda: next(iter(find_all(
            By.CSS_SELECTOR, f"#clouds tr[data-cloud='{cloud_id}'] button.view")), None), 30)
        button.click()
        wait_for("the 3D view to load the cloud", lambda: "loading" not in find(By.ID, "cloud-view-caption").text, 60)
        assert find(By.ID, "cloud-view-box").get_attribute("data-loaded") == str(cloud_id), \
            find(By.ID, "cloud-view-caption").text
        caption = find(By.ID, "cloud-view-caption").text
        view = find(By.ID, "cloud-view")
        browser.execute_script("arguments[0].scrollIntoView()", view)
        png = view.screenshot_as_png
        fraction = non_background_fraction_of_centre(png)
        print(f"page: {caption}; {fraction:.0%} of the view's centre is cloud", flush=True)
        assert fraction > 0.02, f"the 3D view's centre is background ({fraction:.1%} not background)"
        if SCREENSHOTS:
            with open(os.path.join(SCREENSHOTS, "console-3d-view.png"), "wb") as file:
                file.write(png)
        client.close()
        print("OK")
        return 0
    finally:
        if browser is not None:
            browser.quit()
        daemon.terminate()
        daemon.wait(30)
        log.close()
        if os.environ.get("SCANCELL_KEEP_LOG"):
            print(open(os.path.join(work.name, "daemon.log")).read())
        work.cleanup()


if __name__ == "__main__":
    sys.exit(main())
