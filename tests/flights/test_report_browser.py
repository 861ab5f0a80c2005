"""Flight reports opened in a real headless browser (the system's Chromium, driven by
Playwright): a lockstep ``sim``, a ``sim --processes`` and a board-style ``fly`` (the SITL as
a separate vehicle: the companion's logs only, no truth). And ``fly --live`` watched as a
Foxglove WebSocket client while it flies."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from beesight.companion.report.figures import TIMELINE_ROWS
from beesight.companion.telemetry.layout import TOPIC_FLOW, TOPIC_IMAGE, TOPIC_REGIONS
from beesight.sitl.bench.flights import run_batch
from beesight.sitl.bench.foxglove_client import receive
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.processes import run_processes
from beesight.sitl.flights.sim import configure, run_sim
from tests.process_helpers import Sitl, fly, wait_for_line

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def open_in_browser(path, screenshot=None) -> dict:
    """Load ``path`` offline in Chromium; what the page shows and any console errors."""
    from playwright.sync_api import sync_playwright

    assert CHROMIUM, "Chromium is needed (Debian: apt-get install chromium; .ci/install does)"
    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1250, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.route("http*://**", lambda route: route.abort())  # offline: nothing fetched
            page.goto(path.as_uri())
            page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length")
            seen = page.evaluate(
                """() => ({
                verdict: document.querySelector('#verdict')?.innerText || '',
                plots: [...document.querySelectorAll('.js-plotly-plot')].map(p => ({
                    id: p.id,
                    traces: p.querySelectorAll('.scatterlayer .trace, .heatmaplayer .hm').length,
                    subplots: p.querySelectorAll('.cartesianlayer .subplot').length})),
                images: [...document.querySelectorAll('figure img')].map(i => i.naturalWidth),
                tables: document.querySelectorAll('table').length,
                links: [...document.querySelectorAll('a')].map(a => a.getAttribute('href')),
            })"""
            )
            if screenshot is not None:
                page.screenshot(path=str(screenshot), full_page=False)
        finally:
            browser.close()
    seen["errors"] = errors
    return seen


def check_report(seen: dict, verdict_words: tuple[str, ...]) -> None:
    assert not seen["errors"], seen["errors"]
    assert any(w in seen["verdict"] for w in verdict_words), seen["verdict"]
    plots = {p["id"]: p for p in seen["plots"]}
    assert set(plots) == {"map", "timeline"}, plots
    assert plots["map"]["traces"] >= 1
    rows = len(TIMELINE_ROWS)
    assert plots["timeline"]["subplots"] == rows and plots["timeline"]["traces"] >= rows, plots
    assert seen["images"] and all(w > 0 for w in seen["images"]), "key frames shown"
    assert seen["tables"] >= 3


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lockstep")
    run_sim(configure(None, "pillars", None, None, 1), out, duration_s=10.0, progress=False)
    return out


def test_a_lockstep_report_in_a_browser(lockstep_run, tmp_path):
    seen = open_in_browser(lockstep_run / "report.html", tmp_path / "report.png")
    check_report(seen, ("Ended", "Reached", "Collided", "Held"))
    assert "flew its set time" in seen["verdict"] and "% of the way" in seen["verdict"]
    shot = cv2.imread(str(tmp_path / "report.png"))
    assert shot is not None and shot.std() > 10, "a page drawn, not blank"


def test_a_processes_report_in_a_browser(tmp_path):
    cfg = configure(None, "straight_corridor", None, None, 0)
    out, metrics = run_processes(cfg, tmp_path / "run", 15.0)
    seen = open_in_browser(out / "report.html")
    check_report(seen, ("Ended", "Reached"))
    assert "processes" not in seen["verdict"]
    # the SITL's truth tied to the companion's clock, and beside its MCAP on Unix time
    sitl = json.loads((out / "sitl.json").read_text())
    frames = (out / "fly" / "frames.csv").read_text().splitlines()
    traj = (out / "sitl" / "trajectory.csv").read_text().splitlines()
    t_first_frame = float(frames[1].split(",")[0])
    assert float(traj[1].split(",")[0]) + sitl["clock_offset_s"] < t_first_frame
    assert float(traj[-1].split(",")[0]) + sitl["clock_offset_s"] > t_first_frame
    with (
        open(out / "sitl" / "truth.mcap", "rb") as fh,
        open(out / "fly" / "flight.mcap", "rb") as g,
    ):
        truth, fly = make_reader(fh).get_summary(), make_reader(g).get_summary()
    assert {c.topic for c in truth.channels.values()} == {"/sitl/world", "/sitl/truth_tf"}
    overlap = min(truth.statistics.message_end_time, fly.statistics.message_end_time) - max(
        truth.statistics.message_start_time, fly.statistics.message_start_time
    )
    assert overlap > 10e9, "the two files on one time line"


@pytest.fixture(scope="module")
def board_run(tmp_path_factory):
    """A board's flight: ``fly --live`` against the SITL as a vehicle on its own, watched by
    a Foxglove client while it flies; then the run folder has only the companion's logs."""
    tmp = tmp_path_factory.mktemp("board")
    sitl = Sitl(tmp, world="straight_corridor")
    port = free_port()
    proc, log_dir = fly(sitl, tmp, "--takeoff", "1.5", "--duration", "14", "--live", str(port))
    try:
        wait_for_line(proc, "live view on ws://127.0.0.1", 60)
        wait_for_line(proc, "state no_frame_yet -> engaged", 60)
        live = receive(f"ws://127.0.0.1:{port}", [TOPIC_IMAGE, TOPIC_FLOW, TOPIC_REGIONS], 4.0)
        out, _ = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
        sitl.stop()
    assert proc.returncode == 0, out
    return log_dir, live, out


def test_fly_live_serves_images_and_flow_to_a_foxglove_client(board_run):
    _, live, _ = board_run
    got = live["messages"]
    channels = {c["topic"]: c for c in live["channels"]}
    assert channels[TOPIC_IMAGE]["schemaName"] == "foxglove.CompressedImage"
    images, flows, regions = got[TOPIC_IMAGE], got[TOPIC_FLOW], got.get(TOPIC_REGIONS, [])
    assert len(regions) >= 25, "every frame's L/M/R, about 10 a second for 4 s"
    assert 0.2 <= len(images) / len(regions) <= 0.5, "the camera throttled to a third"
    _, first = images[0]
    img = cv2.imdecode(np.frombuffer(first.data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img.shape == (100, 160), "downscaled by half for the link"
    # each image's annotations (the 4 s window may cut between an image and its annotations)
    assert abs(len(flows) - len(images)) <= 1 and any(len(f.points) for _, f in flows)
    assert {"left", "middle", "right"} <= set(regions[-1][1])
    times = [t for t, _ in regions]
    assert times == sorted(times)


def test_a_board_flights_report_in_a_browser(board_run, tmp_path):
    log_dir, _, out = board_run
    assert "report" in out and (log_dir / "report.html").exists(), "fly wrote its report"
    assert not (log_dir / "metrics.json").exists(), "a board's folder: no truth"
    seen = open_in_browser(log_dir / "report.html")
    check_report(seen, ("No truth",))
    run = json.loads((log_dir / "run.json").read_text())
    assert run["finished"]


def test_the_bench_comparison_page_links_each_flights_report(tmp_path):
    run_batch(
        ["straight_corridor"],
        ["center_flying"],
        ["lucas_kanade"],
        2,
        tmp_path,
        5.0,
        workers=2,
        progress=False,
    )
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page()
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.route("http*://**", lambda route: route.abort())
        page.goto((tmp_path / "index.html").as_uri())
        assert "2 flights, 0 collisions" in page.inner_text("#verdict")
        assert page.locator(".seeds a").count() == 2 and page.locator(".bar span").count() >= 1
        page.click(".seeds a >> nth=1")
        page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length")
        assert "flights/ardupilot-straight_corridor-center_flying-lucas_kanade-s1" in page.url
        assert page.inner_text("#verdict")
        browser.close()
    assert not errors, errors
