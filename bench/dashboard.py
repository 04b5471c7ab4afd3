"""What the dashboard costs the twin, and whether it keeps up with a big swarm.

    python -m bench.dashboard [--duration 120] [--robots 5] [--feed-s 60] [--browser]

1. Real-time factor of the twin as ``swarm-twin up`` runs it (the world and the dashboard share
   one process and one zenoh router; one agent process per robot), in lockstep so that the
   figure is the most the machine can do: simulated seconds per wall second without a
   dashboard, then with one attached and a client connected (a websocket client that reads
   every message viser sends, as a browser would), and their ratio. Lockstep runs are
   deterministic, so both must give the same results; the benchmark says whether they did.
2. A 20-robot, 100-block feed: 30 simulated s of a real ``World`` of 20 robots (a block dug
   each second), recorded up front and played in a loop, its ``WorldState`` and each robot's
   ``AgentState`` published at 10 Hz (times ``--feed-speed``: a twin running faster than real
   time publishes faster; the dashboard refreshes at most ``UPDATE_HZ``, 12 a second) onto an
   in-memory bus where a ``DashboardApp`` with a connected client shows them. Reported: the
   dashboard's update rate (refreshes per second with new data), the cost of one refresh, the
   messages per second its client receives, and the process's RSS sampled over the run (it
   must not grow). With ``--browser`` (and ``/usr/bin/chromium``), headless chromium is the
   client: reported are how often the page's text of the world's clock changes (each refresh
   advances it: updates received and rendered in the browser) and its frames drawn per second.

Each measurement runs in its own child process (a process that has opened zenoh must not fork
agents, and RSS is then the dashboard's own).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import threading
import time

from bench.browser_probe import COUNT_JS, RENDERS_JS, print_js_profile
from bench.feed_tape import publish_tape, record_tape
from bench.ws_client import WsClient

CHROMIUM = "/usr/bin/chromium"


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


# --- 1. real-time factor with and without a dashboard --------------------------------------------


def one_twin(robots: int, duration: float, dashboard: bool) -> dict:
    """Run one lockstep twin the way ``swarm-twin up`` wires it; returns the figures."""
    import zenoh

    from twin.experiments.files import dumps_result
    from twin.launch.runner import spawn_agents, stop_processes
    from twin.protocol.config import RunConfig
    from twin.protocol.transport import free_port, free_tcp_endpoint, zenoh_config
    from twin.world.node import WorldNode

    config = RunConfig(scenario="combined", robots=robots, seed=1, duration=duration,
                       clock="lockstep", maintenance="auto",
                       run_id=f"benchdash{os.getpid()}")  # fmt: skip
    endpoint = free_tcp_endpoint()
    procs = spawn_agents(config, endpoint)
    try:
        with zenoh.open(zenoh_config(mode="router", listen=[endpoint])) as session:
            node = WorldNode(session, config)
            app = client = None
            if dashboard:
                from dashboard.app import DashboardApp

                app = DashboardApp(session, config.run_id, port=free_port())
                client = WsClient(app.server.get_port())
            started = {}

            def progress(t, _d):
                started.setdefault("wall", time.perf_counter())
                started.setdefault("t", t)

            node.progress = progress
            try:
                result = node.run()
            finally:
                wall = time.perf_counter()
                if client is not None:
                    client.close()
                if app is not None:
                    app.stop()
                node.close()
    finally:
        stop_processes(procs)
    # timed from the first simulated second on: agents' start-up is not the twin's speed
    sim = duration - started.get("t", 0.0)
    rate = sim / max(1e-9, wall - started.get("wall", wall))
    result["config"].pop("run_id")
    result.pop("rejected_messages", None)
    return {"rate": rate, "digest": hashlib.sha256(dumps_result(result)).hexdigest(),
            "blocks": result["blocks_excavated"]}  # fmt: skip


# --- 2. the 20-robot, 100-block feed -------------------------------------------------------------


def _open_browser_client(app, viewport: tuple[int, int], dpr: float | None):
    """Headless chromium on the dashboard's page, counting refreshes rendered; (pw, page)."""
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=[
        "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--no-first-run", "--disable-quic",
        "--js-flags=--expose-gc"])  # fmt: skip
    page = b.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    page.add_init_script(RENDERS_JS)
    page.goto(app.url + (f"/?fixedDpr={dpr:g}" if dpr else ""))
    page.wait_for_selector("text=/t = [0-9.]+ s/", timeout=60_000)
    # viser's websocket lives in a web worker, out of Playwright's sight: count instead how
    # often the page's own text of the world's clock changes, i.e. refreshes rendered
    page.evaluate(COUNT_JS)
    return pw, page


def _measure_feed(app, client, page, refreshes: list, cost: list, seconds: float, robots: int,
                  info: dict) -> dict:  # fmt: skip
    """Sample RSS (and the page's JS heap) once a second after warm-up; the feed's figures."""
    rss, heap = [], []
    t_end = time.monotonic() + seconds
    warm = time.monotonic() + min(10.0, seconds / 4)  # scene built, caches warm
    f0 = None
    while time.monotonic() < t_end:
        time.sleep(1.0)
        now = time.monotonic()
        if now >= warm:
            if f0 is None:
                f0 = (now, client.frames if client else page.evaluate("window.__updates"),
                      len(refreshes), page.evaluate("window.__frames") if page else 0,
                      page.evaluate("window.__renders") if page else 0)  # fmt: skip
            if page is not None and f0[0] == now:
                page.evaluate("window.__long_frames.length = 0")  # (the warm-up's own)
            rss.append(_rss_mb())
            if page is not None:  # the page's own JavaScript heap (Chromium's performance.memory)
                # after a full collection: what the page retains, not its garbage
                heap.append(page.evaluate("(gc(), performance.memory.usedJSHeapSize)") / 2**20)
    now = time.monotonic()
    n_frames = (client.frames if client else page.evaluate("window.__updates")) - f0[1]
    fps = (page.evaluate("window.__frames") - f0[3]) / (now - f0[0]) if page else float("nan")
    n_refresh = len(refreshes) - f0[2]
    return {
        "robots": robots,
        "blocks": app.scene.total_blocks if app.scene else 0,
        "refresh_hz": n_refresh / (now - f0[0]),
        "refresh_ms_median": 1000 * sorted(cost)[len(cost) // 2] if cost else float("nan"),
        "refresh_ms_p95": 1000 * sorted(cost)[int(len(cost) * 0.95)] if cost else float("nan"),
        "client_msgs_per_s": n_frames / (now - f0[0]),
        "browser_fps": fps,
        "browser_renders_per_s": (page.evaluate("window.__renders") - f0[4]) / (now - f0[0])
        if page
        else float("nan"),
        "rss_mb": rss,
        "js_heap_mb": heap,
        "long_frames_ms": page.evaluate("window.__long_frames") if page else [],
        "world_ticks_per_s": info["world_tps"],
    }


def _time_refreshes(app, refreshes: list[float], cost: list[float]) -> None:
    """Wrap ``app.update``: each refresh with new data (not an idle tick of the loop) appends
    its time to ``refreshes`` and its cost to ``cost``."""
    inner = app.update

    def timed_update() -> None:
        seen = app._seen
        t = time.perf_counter()
        inner()
        if app._seen != seen:  # a refresh with new data (not an idle tick of the loop)
            refreshes.append(time.monotonic())
            cost.append(time.perf_counter() - t)

    app.update = timed_update


def _start_js_profiler(page):
    """Chromium's sampling profiler on the page (1 ms), started; read with Profiler.stop."""
    profiler = page.context.new_cdp_session(page)
    profiler.send("Profiler.enable")
    profiler.send("Profiler.setSamplingInterval", {"interval": 1000})
    profiler.send("Profiler.start")
    return profiler


def feed(
    robots: int,
    seconds: float,
    browser: bool,
    viewport: tuple[int, int] = (1600, 1000),
    dpr: float | None = None,
    speed: float = 1.0,
) -> dict:
    """A DashboardApp fed by a real World of ``robots`` robots (played back at ``speed`` x real
    time); its rates and RSS over time."""
    import zenoh

    from dashboard.app import DashboardApp
    from twin.protocol.config import RunConfig
    from twin.protocol.transport import free_port, in_memory_config
    from twin.protocol.wire import Keys
    from twin.world.world import World

    config = RunConfig(scenario="combined", robots=robots, seed=2, duration=86400.0,
                       clock="realtime", maintenance="operator", run_id="benchfeed")  # fmt: skip
    keys = Keys(config.run_id)
    world = World(config)
    world.reset()
    session = zenoh.open(in_memory_config())
    stop = threading.Event()
    info = {"world_tps": 0.0}

    # 30 simulated s, played in a loop (t goes back: a reset, as in a run)
    tape = record_tape(world, robots, 300)

    app = DashboardApp(session, config.run_id, port=free_port())
    refreshes: list[float] = []
    cost: list[float] = []
    _time_refreshes(app, refreshes, cost)
    tape_args = (session, keys, config, robots, tape, stop, info, speed)
    pub = threading.Thread(target=publish_tape, daemon=True, args=tape_args)
    pub.start()
    page = pw = client = None
    if browser:
        pw, page = _open_browser_client(app, viewport, dpr)
    else:
        client = WsClient(app.server.get_port())
    profiler = None
    if page is not None and os.environ.get("SWARM_TWIN_PROFILE_JS"):
        profiler = _start_js_profiler(page)
    out = _measure_feed(app, client, page, refreshes, cost, seconds, robots, info)
    if profiler is not None:
        print_js_profile(profiler.send("Profiler.stop")["profile"])
    stop.set()
    pub.join(timeout=5.0)
    if page is not None:
        page.context.browser.close()
        pw.stop()
    if client is not None:
        client.close()
    app.stop()
    session.close()
    return out


# --- driver ------------------------------------------------------------------------------------


def _viewport(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--viewport: WIDTHxHEIGHT, got {text!r}") from None
    if not (200 <= w <= 8000 and 200 <= h <= 8000):
        raise argparse.ArgumentTypeError(f"--viewport: each side in [200, 8000], got {text!r}")
    return w, h


def _feed_speed(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not 0.1 <= x <= 10.0:
        raise argparse.ArgumentTypeError(f"--feed-speed: a number in [0.1, 10], got {text!r}")
    return x


def _child(args: list[str]) -> dict:
    out = subprocess.run([sys.executable, "-m", "bench.dashboard", *args], capture_output=True,
                         text=True, check=False)  # fmt: skip
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if os.environ.get("SWARM_TWIN_PROFILE_JS"):
        print(out.stderr, file=sys.stderr, end="")  # (the child's profile)
    if out.returncode != 0 or not lines:
        raise SystemExit(f"bench child {args} failed:\n{out.stderr[-3000:]}")
    return json.loads(lines[-1])


def _report_twin(args) -> None:
    """Part 1: the twin's real-time factor without and with a dashboard, in child processes."""
    common = ["--robots", str(args.robots), "--duration", str(args.duration)]
    print(
        f"# 1. {args.robots} robots, combined, {args.duration:.0f} simulated s, lockstep, "
        "world + dashboard in one process, agents in their own"
    )
    base = _child(["--child", "twin", *common])
    dash = _child(["--child", "twin-dashboard", *common])
    print(f"{'without dashboard':<26}{base['rate']:8.2f} sim s / wall s")
    print(f"{'with dashboard + client':<26}{dash['rate']:8.2f} sim s / wall s")
    print(
        f"# with / without: {dash['rate'] / base['rate']:.3f}; identical results: "
        f"{'yes' if base['digest'] == dash['digest'] else 'NO'}"
    )


def _report_feed(args, f: dict) -> None:
    """Part 2: print the feed's figures and whether the dashboard kept up in bounded memory."""
    rss = f["rss_mb"]
    client = "chromium" if args.browser else "websocket client"
    print(
        f"# 2. feed: {f['robots']} robots, {f['blocks']} blocks, {args.feed_s:.0f} wall s, "
        f"at {args.feed_speed:g}x real time, client: {client}"
    )
    print(f"dashboard refreshes       {f['refresh_hz']:8.2f} Hz (new data each)")
    print(
        f"one refresh               {f['refresh_ms_median']:8.1f} ms median, "
        f"{f['refresh_ms_p95']:.1f} ms p95"
    )
    what = "clock text changes / s in the page" if args.browser else "messages / s"
    print(f"client receives           {f['client_msgs_per_s']:8.2f} {what}")
    half = len(rss) // 2
    first, last = max(rss[:half] or rss), max(rss[half:] or rss)
    if args.browser:
        print(f"browser renders the scene {f['browser_renders_per_s']:8.1f} times / s")
        long = sorted(f.get("long_frames_ms") or [])
        print(
            f"frames over 100 ms        {len(long):8d} (two refreshes may show as one), the "
            f"longest {long[-1] if long else 0} ms"
        )
    print(
        f"feed publishes            {f['world_ticks_per_s'] / 10:8.1f} Hz of WorldState "
        "(the refresh rate's ceiling, up to the dashboard's own)"
    )
    print(
        f"RSS                       {rss[0]:8.1f} MB first, {last:.1f} MB last; peak of the "
        f"second half - peak of the first: {last - first:+.1f} MB"
    )
    heap = f.get("js_heap_mb") or []
    if heap:  # the page's JavaScript heap after a full collection, sampled once a second
        h = len(heap) // 2
        print(
            f"page JS heap              {heap[0]:8.1f} MB first, {heap[-1]:.1f} MB last; peak "
            f"of the second half - peak of the first: {max(heap[h:]) - max(heap[:h]):+.1f} MB"
        )
    from dashboard.app import UPDATE_HZ  # (here: the twin's children need no viser)

    ceiling = min(f["world_ticks_per_s"] / 10, UPDATE_HZ)
    ok = f["refresh_hz"] >= 0.9 * ceiling and last - first < 20.0
    print(
        f"# a refresh for every WorldState up to the dashboard's {UPDATE_HZ:g} Hz (within 10 %) "
        f"and bounded memory: {'yes' if ok else 'NO'}"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.dashboard", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--duration", type=float, default=120.0, help="simulated s per twin run")
    p.add_argument("--robots", type=int, default=5, help="swarm of the twin runs")
    p.add_argument("--feed-robots", type=int, default=20)
    p.add_argument("--feed-s", type=float, default=60.0, help="wall seconds of the feed test")
    p.add_argument("--browser", action="store_true", help="headless chromium as the client")
    p.add_argument("--viewport", type=_viewport, default=(1600, 1000), metavar="WxH",
                   help="browser window in CSS pixels (default 1600x1000)")  # fmt: skip
    p.add_argument("--dpr", type=float, default=None,
                   help="viser's fixed device-pixel ratio (URL ?fixedDpr=): 0.5 quarters the "
                   "pixels a software-rendered browser draws (default: adaptive)")  # fmt: skip
    p.add_argument("--feed-speed", type=_feed_speed, default=1.0, metavar="X",
                   help="the feed as a twin at X times real time publishes it: WorldState at "
                   "10 X Hz, X in [0.1, 10] (default 1)")  # fmt: skip
    p.add_argument("--skip-twin", action="store_true", help="only the feed test")
    p.add_argument("--child", choices=("twin", "twin-dashboard", "feed"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child == "feed":
        a = args
        print(json.dumps(feed(a.feed_robots, a.feed_s, a.browser, a.viewport, a.dpr, a.feed_speed)))
        return 0
    if args.child:
        print(json.dumps(one_twin(args.robots, args.duration, args.child == "twin-dashboard")))
        return 0

    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, load average {os.getloadavg()[0]:.1f}"
    )
    if not args.skip_twin:
        _report_twin(args)
    fargs = ["--child", "feed", "--feed-robots", str(args.feed_robots), "--feed-s",
             str(args.feed_s), "--viewport", "x".join(map(str, args.viewport))]  # fmt: skip
    fargs += ["--browser"] if args.browser else []
    fargs += ["--dpr", str(args.dpr)] if args.dpr else []
    fargs += ["--feed-speed", str(args.feed_speed)]
    _report_feed(args, _child(fargs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
