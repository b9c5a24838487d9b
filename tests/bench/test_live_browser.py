#!/usr/bin/python3
"""The live view in a real browser.

Headless Chromium, driven by selenium through chromedriver (Debian: chromium, chromium-driver,
python3-selenium; scripts/setup.sh installs them), opens the page of a running real-clock
`axisbench run --live` against the built-in emulator, sees the plots (dygraphs, from Debian's
libjs-dygraphs as the server serves it) advance, zooms one by dragging and sees every plot hold
that window while rows still arrive, goes back to live with a double-click, sees the page
reconnect its closed stream without holding a row twice, presses STOP and
sees the state become spool_down, then disarmed. Screenshots of the page go into --out (and,
with --docs-screenshot, one to that path: docs/live-view.png is made this way).

Every wait is for a condition, bounded so that a session that never gets there fails the test
instead of hanging it; no duration is asserted. Registered with CTest under the label `browser`
(`ctest -L browser`).

    tests/bench/test_live_browser.py --axisbench build/bench/axisbench --out /tmp/live_browser
"""

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

# Bounds on the waits (not expectations): generous, for a loaded shared machine.
START_S = 60.0  # the process prints its live-view line
CLOSED_LOOP_S = 180.0  # checks (node-ID allocation on the ap_periph profile), calibration, spool-up
ADVANCE_S = 60.0  # the page shows 2 s more of session time, and its plot changes
STOP_S = 120.0  # after STOP: spool-down, then disarmed
EXIT_S = 180.0  # the process writes its report and exits


def wait_until(what, condition, bound_s, poll_s=0.05):
    """Polls condition() until it returns something truthy; fails naming `what` past bound_s."""
    deadline = time.monotonic() + bound_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not seen within {bound_s:g} s: {what}")
        time.sleep(poll_s)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_browser():
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        sys.exit("python3-selenium is not installed (scripts/setup.sh installs it)")
    chromium = shutil.which("chromium")
    chromedriver = shutil.which("chromedriver")
    if not chromium or not chromedriver:
        sys.exit("chromium and chromium-driver are not installed (scripts/setup.sh installs them)")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                 "--window-size=1400,1000", "--no-first-run", "--disable-extensions"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=chromedriver), options=options)


def zoom_and_back(driver, running):
    """A drag across the middle of the first plot zooms every plot to the dragged time span,
    which then stays put while rows keep arriving; a double-click goes back to the live window."""
    from selenium.webdriver.common.action_chains import ActionChains
    ranges = "return PLOTS.map(p => p.graph.xAxisRange());"
    newest = "return rows[rows.length - 1].t_s;"
    live = driver.execute_script(ranges)
    span = live[0][1] - live[0][0]
    plot = driver.find_element("css selector", "#plots .plot")
    width = plot.size["width"]
    # From 30 % to 60 % of the plot's width, at mid-height (offsets are from the centre).
    ActionChains(driver).move_to_element_with_offset(plot, int(-0.2 * width), 0).click_and_hold() \
        .move_by_offset(int(0.1 * width), 0).move_by_offset(int(0.2 * width), 0).release() \
        .perform()
    wait_until("the page saying it is zoomed", running(lambda: driver.execute_script(
        "return zoomed;") and driver.find_element("id", "zoomed").is_displayed()), ADVANCE_S)
    zoomed = driver.execute_script(ranges)
    assert 0.1 * span < zoomed[0][1] - zoomed[0][0] < 0.5 * span, (live, zoomed)
    assert all(r == zoomed[0] for r in zoomed), f"every plot shows the zoomed window: {zoomed}"
    t_zoom = driver.execute_script(newest)
    wait_until("rows arriving while zoomed", running(
        lambda: driver.execute_script(newest) >= t_zoom + 1.0), ADVANCE_S)
    assert driver.execute_script(ranges) == zoomed, "the zoomed window held while rows arrived"
    driver.save_screenshot(str(driver.axisbench_out / "live-zoomed.png"))
    if driver.axisbench_docs_screenshot:
        docs = Path(driver.axisbench_docs_screenshot)
        shutil.copyfile(driver.axisbench_out / "live-zoomed.png",
                        docs.with_name(docs.stem + "-zoomed" + docs.suffix))
    print(f"test_live_browser: zoomed from {live[0]} to {zoomed[0]} on every plot")

    ActionChains(driver).double_click(plot).perform()
    wait_until("the page back to live", running(lambda: not driver.execute_script(
        "return zoomed;")), ADVANCE_S)

    def following():
        r = driver.execute_script(ranges)
        return r[0][1] > zoomed[0][1] + 1.0 and abs((r[0][1] - r[0][0]) - span) < 1e-6 * span
    wait_until("the plots following the session again, the window as before", running(following),
               ADVANCE_S)


def reconnect(driver, running):
    """The stream closed under the page: it reconnects, and the 10 s the server replays then
    replace what the page held of them, so its rows stay one per step, in order."""
    in_order = "return rows.every((r, i) => i === 0 || r.step > rows[i - 1].step);"
    got = driver.execute_script("return got;")
    first = driver.execute_script("return rows[0].step;")
    driver.execute_script("stream.close();")
    wait_until("the page streaming again after its stream was closed",
               running(lambda: driver.execute_script("return got;") > got + 100), ADVANCE_S)
    assert driver.execute_script(in_order), "no row twice or out of order after the replay"
    assert driver.execute_script("return rows[0].step;") == first, "the rows before the replay kept"
    print(f"test_live_browser: reconnected; {driver.execute_script('return rows.length;')} rows "
          "held, one per step, in order")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--axisbench", required=True, help="the axisbench binary")
    ap.add_argument("--out", required=True, help="output folder (emptied first)")
    ap.add_argument("--docs-screenshot", help="also save the closed-loop screenshot here (and "
                    "the zoomed one beside it, its name ending -zoomed)")
    args = ap.parse_args()

    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    session_dir = out / "session"
    port = free_port()
    # A real-clock run on the built-in emulator, long enough that only the STOP ends it early;
    # the timing limits widened as tests/vcan/vm-session.toml widens them (the machine may be
    # loaded: this test is about the page, not about the monitors tripping first).
    command = [args.axisbench, "run", "--live", f"127.0.0.1:{port}", "--duration", "120",
               "--profile", "square:low=0,high=0.05,period=2", "--out", str(session_dir),
               "--quiet", "--set", "session.spool_down_s=3",
               "--set", f"session.calibration_file={out / 'calibration.json'}",
               "--set", "safety.overrun_late_us=15000", "--set", "safety.overrun_budget_s=1.0",
               "--set", "safety.imu_silence_timeout_s=0.5",
               "--set", "safety.esc_silence_timeout_s=1.0",
               "--set", "safety.tracking_error_limit_rad=0.3",
               # A starved real-clock emulator (a loaded CTest machine) shakes the rig: the
               # accelerometer's angle then jumps, and the tilt and drift monitors would abort.
               "--set", "safety.tilt_limit_rad=0.6", "--set", "safety.drift_limit_rad=0.5"]
    env = dict(os.environ, HOME=str(out / "home"))
    (out / "home").mkdir()
    console = open(out / "axisbench.stderr", "w+")
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=console, env=env)
    driver = None
    try:
        def live_line():
            console.seek(0)
            for line in console.read().splitlines():
                if line.startswith("live view: "):
                    return line
            if process.poll() is not None:
                raise AssertionError(f"axisbench exited ({process.returncode}) before serving")
            return None

        line = wait_until("the 'live view:' line on the console", live_line, START_S)
        url = line.split()[2]
        print(f"test_live_browser: {line}")

        driver = start_browser()
        driver.axisbench_out = out
        driver.axisbench_docs_screenshot = args.docs_screenshot
        driver.get(url)
        assert driver.title == "axisbench live", driver.title

        def state():
            return driver.find_element("id", "state").text

        def running(condition):
            """condition(), failing at once if the session's process has ended."""
            def check():
                if process.poll() is not None:
                    console.seek(0)
                    raise AssertionError(f"axisbench ended ({process.returncode}) before STOP:\n"
                                         + console.read())
                return condition()
            return check

        wait_until("the page showing closed_loop", running(lambda: state() == "closed_loop"),
                   CLOSED_LOOP_S, poll_s=0.1)

        # The plots advance: the newest row the page holds moves on in session time, and the
        # first plot's pixels change.
        newest = "return rows.length ? rows[rows.length - 1].t_s : null;"
        image = "return document.querySelector('#plots canvas').toDataURL();"
        t0 = wait_until("rows on the page", running(lambda: driver.execute_script(newest)),
                        ADVANCE_S)
        picture0 = driver.execute_script(image)
        wait_until("the page's newest row 2 s of session time further on",
                   running(lambda: driver.execute_script(newest) >= t0 + 2.0), ADVANCE_S)
        wait_until("the first plot redrawn differently",
                   running(lambda: driver.execute_script(image) != picture0), ADVANCE_S)
        rows_held = driver.execute_script("return rows.length;")
        assert state() == "closed_loop", f"still in closed loop before STOP, not {state()}"
        driver.save_screenshot(str(out / "live-closed-loop.png"))
        if args.docs_screenshot:
            shutil.copyfile(out / "live-closed-loop.png", args.docs_screenshot)
        # The page's script ran without an error (a missing favicon is the browser's request).
        errors = [e for e in driver.get_log("browser")
                  if e["level"] == "SEVERE" and "favicon.ico" not in e["message"]]
        assert not errors, f"errors in the page: {errors}"

        zoom_and_back(driver, running)
        reconnect(driver, running)

        # STOP: the first press spools down.
        driver.find_element("id", "stop").click()
        wait_until("the page saying it spools down",
                   lambda: "spooling down" in driver.find_element("id", "stopmsg").text,
                   STOP_S)
        seen = []

        def disarmed():
            s = state()
            if not seen or seen[-1] != s:
                seen.append(s)
            if s == "spool_down" and not (out / "live-spool-down.png").exists():
                driver.save_screenshot(str(out / "live-spool-down.png"))
            return s == "disarmed"

        wait_until("the page showing disarmed after STOP", disarmed, STOP_S, poll_s=0.02)
        timeline = driver.find_element("id", "tltext").text
        driver.save_screenshot(str(out / "live-disarmed.png"))
        print(f"test_live_browser: states shown after STOP: {' > '.join(seen)}; "
              f"timeline: {timeline}")
        # spool_down then disarmed: in the state label as it changed, or (had a poll fallen
        # between) in the page's state timeline, which lists every state entered in order.
        states = [e.rsplit(" ", 1)[0] for e in timeline.split(" > ")]
        assert "spool_down" in seen or "spool_down" in states, (seen, timeline)
        if "spool_down" in seen:
            assert seen.index("spool_down") < seen.index("disarmed"), seen
        if "spool_down" in states and "disarmed" in states:
            assert states.index("closed_loop") < states.index("spool_down") < \
                states.index("disarmed"), timeline

        code = wait_until("axisbench exiting", lambda: process.poll() is not None, EXIT_S)
        assert code and process.returncode == 0, f"exit status {process.returncode}"
        session = json.loads((session_dir / "session.json").read_text())
        assert session["end_state"] == "disarmed", session["end_state"]
        assert session["operator_stop"] is True, "the stop came from the page"
        assert session["stop_signal"] == "stop request", session["stop_signal"]
        assert session["counters"]["live"]["stop_requests"] == 1, session["counters"]["live"]
        print(f"test_live_browser: ok ({rows_held} rows on the page before STOP; screenshots "
              f"in {out})")
    finally:
        if driver is not None:
            driver.quit()
        if process.poll() is None:
            # The test failed with the session still running: a stop, as the operator would.
            process.send_signal(2)
            try:
                process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                process.kill()
        console.close()


if __name__ == "__main__":
    main()
