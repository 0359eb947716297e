"""The live view (issue 21): rlbam run's decisions drawn in a real headless browser (Debian's
chromium through its chromedriver, driven by selenium), served on 127.0.0.1 only, and a server
that hands a slow browser the newest frame instead of holding the loop back."""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from rlbam.runtime.live_view import LiveView, ViewSink, ViewSource, view_frame
from rlbam.runtime.loop import RuntimeConfig, run
from rlbam.runtime.sources import SimulatorSource
from rlbam.world.saliency import ground_truth
from rlbam.world.scene import TARGETS
from rlbam.world.simulator import simulate
from rlbam.validation import OraclePolicy

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


class ListSink:
    broken = False

    def __init__(self):
        self.decisions = []

    def write(self, decision):
        self.decisions.append(decision)

    def close(self):
        pass


def browser():
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not Path(p).exists()]
    if missing:
        if os.environ.get("RLBAM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"RLBAM_REQUIRE_BROWSER=1 but {missing} missing (apt-get install chromium chromium-driver)")
        pytest.skip(f"{missing} missing (apt-get install chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM  # Debian's browser and driver: Selenium Manager downloads nothing
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,900",
                "--no-proxy-server", "--disable-background-networking"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)


def wait_for(driver, script, predicate, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = driver.execute_script(script)
        if predicate(value):
            return value
        time.sleep(0.05)
    raise AssertionError(f"{script!r} never satisfied the check in {timeout_s} s (last {value!r})")


def test_the_page_draws_the_current_frame_and_follows_the_decisions(tmp_path):
    seconds, seed = 14.0, 3
    view = LiveView(port=0).start()
    source = ViewSource(SimulatorSource("multiparty", seconds, seed))
    truth = {s.t: TARGETS[ground_truth(s)] for s in simulate("multiparty", seconds, seed)}
    decisions = ListSink()
    sink = ViewSink(decisions, view, source, truth.get)
    result = {}
    loop = threading.Thread(target=lambda: result.update(stats=run(OraclePolicy(), source, sink, RuntimeConfig(duration_s=seconds))))
    driver = None
    try:
        # every asset comes from the server on 127.0.0.1
        page = urllib.request.urlopen(view.url, timeout=5).read().decode()
        assert "/view.js" in page and "http" not in page.replace("http://www.w3.org", "")
        js = urllib.request.urlopen(view.url + "view.js", timeout=5)
        assert js.headers["Content-Type"].startswith("text/javascript")
        driver = browser()
        loop.start()
        driver.get(view.url)
        wait_for(driver, "return window.rlbamView.frames", lambda n: n and n > 5)
        # the persons of the current frame are drawn, one group each, by slot, with cue and EA bar
        wait_for(driver, "return window.rlbamView.last.persons.length", lambda n: n and n >= 2)
        state = driver.execute_script("""
            const f = window.rlbamView.last;
            const groups = [...document.querySelectorAll('#room g.person')];
            return {frame: f, slots: groups.map(g => +g.dataset.slot), activities: groups.map(g => g.dataset.activity),
                    bars: document.querySelectorAll('#room g.person rect.ea-bar').length,
                    target: [...document.querySelectorAll('#room .is-target')].map(g => g.dataset.target),
                    zones: document.querySelectorAll('#room circle.zone').length,
                    facts: Object.fromEntries([...document.querySelectorAll('dd')].map(d => [d.dataset.fact, d.textContent]))};""")
        f = state["frame"]
        assert sorted(state["slots"]) == sorted(p["slot"] for p in f["persons"])
        assert state["activities"] == [p["activity"] for p in f["persons"]]
        assert state["bars"] == len(f["persons"]) and state["zones"] == 2
        if f["target"] not in ("environment",) and (f["target"] != "object" or f["object"]):
            assert state["target"] == [f["target"]]
        assert state["facts"]["target"] == f["target"] and state["facts"]["source"] == f["source"]
        # it follows the decisions as they arrive, with the true target and a running accuracy
        first_tick = f["tick"]
        later = wait_for(driver, "return window.rlbamView.last", lambda g: g and g["tick"] >= first_tick + 30)
        assert later["truth"] in TARGETS and later["accuracy"]["n"] > 0
        facts = driver.execute_script("return Object.fromEntries([...document.querySelectorAll('dd')].map(d => [d.dataset.fact, d.textContent]))")
        assert facts["tick"] != str(first_tick) and "running accuracy" in facts and "true target" in facts
        time.sleep(1.0)
        shot = tmp_path / "live-view.png"
        assert driver.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
        if os.environ.get("RLBAM_VIEW_SCREENSHOT"):
            shutil.copy(shot, os.environ["RLBAM_VIEW_SCREENSHOT"])
    finally:
        if driver is not None:
            driver.quit()
        loop.join(timeout=seconds + 10)
        view.close()
    stats = result["stats"]
    assert view.published == stats.ticks == len(decisions.decisions)  # every tick shown, none lost to the view


def test_a_slow_browser_gets_the_newest_frame_not_a_backlog():
    from websockets.sync.client import connect

    from rlbam.runtime.decision import Decision

    view = LiveView(port=0).start()
    try:
        d = Decision(t=0.0, target="environment", action=7, look_at=(3.0, 0.0, 1.5), confidence=None, margin=None,
                     oversight=False, source="empty", proposal=None)
        # Frames of 1 MiB: a browser that does not read fills the socket's buffers after a few of
        # them, so the server is made to wait for it whatever the machine's speed (small frames
        # would race the publishing loop into the buffers, and how many got there was timing).
        pad = "x" * (1 << 20)
        with connect(f"ws://127.0.0.1:{view.port}/ws", open_timeout=5, max_size=None) as ws:
            view.publish({**view_frame(None, d, tick=1), "pad": pad})
            assert json.loads(ws.recv(timeout=5))["tick"] == 1
            for k in range(2, 502):  # the browser is busy: 500 ticks go by
                view.publish({**view_frame(None, d, tick=k), "pad": pad})
            got = []
            while not got or got[-1] != 501:
                got.append(json.loads(ws.recv(timeout=5))["tick"])
        assert got[-1] == 501 and len(got) < 50  # the newest, not 500 frames of backlog
        assert view.frames_dropped >= 450
    finally:
        view.close()


def test_labels_of_persons_standing_close_do_not_overlap(tmp_path):
    """Five persons in a tight group (as the multiparty scenario's entrances bring them): each
    person's label (slot and cue, EA bar, EA and EAM) stands clear of every other's on the page,
    a moved one tied to its person by a leader line."""
    from rlbam.runtime.decision import Decision
    from rlbam.world.scene import Person, Scene

    scene = Scene(persons=tuple(Person(slot=k, x=2.4 + 0.05 * k, y=0.6 - 0.12 * k, activity="speaking")
                                for k in range(1, 6)), t=0.0)
    d = Decision(t=0.0, target="person1", action=0, look_at=(2.45, 0.48, 1.6), confidence=0.9, margin=2.0,
                 oversight=False, source="policy", proposal="person1")
    view = LiveView(port=0).start()
    driver = None
    try:
        driver = browser()
        driver.get(view.url)
        wait_for(driver, "return document.getElementById('status').dataset.state", lambda s: s == "live")
        view.publish(view_frame(scene, d, tick=1))
        wait_for(driver, "return window.rlbamView.frames", lambda n: n and n >= 1)
        boxes = driver.execute_script("""return [...document.querySelectorAll('#room g.person g.label')].map(l => {
            const r = l.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; });""")
        assert len(boxes) == 5
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], (a, b)
        assert driver.execute_script("return document.querySelectorAll('#room g.person line.leader').length") >= 1
        shot = tmp_path / "crowded.png"
        assert driver.save_screenshot(str(shot))
        if os.environ.get("RLBAM_VIEW_SCREENSHOT"):
            shutil.copy(shot, Path(os.environ["RLBAM_VIEW_SCREENSHOT"]).with_name("live-view-crowded.png"))
    finally:
        if driver is not None:
            driver.quit()
        view.close()


def test_nothing_but_the_page_is_served():
    view = LiveView(port=0).start()
    try:
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(view.url + "etc/passwd", timeout=5)
        assert err.value.code == 404
        assert view.host == "127.0.0.1"
    finally:
        view.close()


def test_rlbam_run_view_prints_its_local_url_and_still_writes_every_decision(tmp_path):
    from typer.testing import CliRunner

    from rlbam.cli import app
    from rlbam.agents.policy_file import MLPPolicy
    import numpy as np

    rng = np.random.default_rng(0)
    policy = MLPPolicy([rng.normal(0, 0.3, (131, 8))], [np.zeros(8)]).save(tmp_path / "p.npz")
    outs = {}
    for name, extra in (("plain", []), ("view", ["--view", "--view-port", "0"])):
        res = CliRunner().invoke(app, ["run", "--policy", str(policy), "--source", "sim:multiparty", "--seconds", "1",
                                       "--sink", str(tmp_path / f"{name}.jsonl"), *extra], env={"COLUMNS": "200"})
        assert res.exit_code == 0, res.output
        outs[name] = res.output
    assert "live view: http://127.0.0.1:" in outs["view"] and "live view" not in outs["plain"]
    # the decisions still go to --sink, every tick (the view only watches)
    plain, viewed = ((tmp_path / f"{n}.jsonl").read_text().splitlines() for n in ("plain", "view"))
    assert plain and viewed  # (how many ticks fit in 1 s depends on the load, so no count is compared)
    assert all(json.loads(line)["target"] for line in viewed)
