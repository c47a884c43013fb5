#!/usr/bin/env python3
"""Render a rerun .rrd in the real rerun web viewer (headless Chromium) and check that it shows data.

usage: screenshot.py RRD OUTDIR [--tab N ...] [--timeout S] [--min-pixels K]

It starts `rerun --serve-web RRD` on two free ports bound to 127.0.0.1, opens the
viewer that this server hosts at 1600x1000 in headless Chromium (SwiftShader WebGL),
waits until the viewer has loaded the recording and its screen stopped changing,
saves OUTDIR/overview.png, then for each --tab N clicks the title of the Nth tab
(1 = the first) of the viewport's tab bar and saves OUTDIR/tab-N.png.

Each screenshot is checked for data: the pixels of the plot colours the recording
uses (straight or alpha-blended over the white plot background) are counted inside
the viewport. A screenshot with fewer than --min-pixels of them fails the run.
What was measured (timings, the viewer's time cursor, the pixel counts) is printed
and written to OUTDIR/measure.json. The server and the browser are ended in every
case (success, failure, timeout, SIGTERM/SIGINT).

Exit status: 0 ok, 1 a check failed (no data, tab not found, timeout), 2 bad usage
or a missing tool.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from pathlib import Path

WIDTH, HEIGHT = 1600, 1000
# While a tab is looked for, the page is this wide (and low): the bar then shows ~30
# tabs. SwiftShader's largest WebGL canvas is 8192 px.
WIDE_W, WIDE_H = 8000, 300
BAR_ROWS = 120  # the top rows of the screen that hold the viewport's tab bar
IDLE = 0.05  # script seconds per second below which the viewer counts as idle

# The series colours of cf-scan's review recording (src/review styles).
DEFAULT_COLOURS = {
    "js": (120, 40, 160),
    "follower": (20, 90, 200),
    "leader": (230, 120, 20),
    "gap": (30, 140, 60),
    "histogram": (70, 110, 160),
}

CHROMIUM_FLAGS = [
    "--headless=new",
    "--no-sandbox",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    f"--window-size={WIDTH},{HEIGHT}",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
]

# The page keeps the viewer's WebHandle in a local variable and calls
# handle.has_panicked() once a second: wrapping that method on the prototype hands
# us the handle (read-only use: active recording, timeline, time cursor, range).
CAPTURE_HANDLE_JS = """() => {
  const p = wasm_bindgen.WebHandle.prototype;
  if (p.__cfscan_wrapped) return;
  const orig = p.has_panicked;
  p.has_panicked = function () { window.__cfscan_handle = this; return orig.call(this); };
  p.__cfscan_wrapped = true;
}"""

STATE_JS = """() => {
  const h = window.__cfscan_handle;
  if (!h) return {handle: false};
  const s = {handle: true, panicked: h.has_panicked()};
  if (s.panicked) { s.panic = h.panic_message(); return s; }
  const rec = h.get_active_recording_id();
  s.recording = rec || null;
  if (!rec) return s;
  const tl = h.get_active_timeline(rec);
  s.timeline = tl || null;
  s.playing = h.get_playing(rec);
  if (tl) {
    const t = h.get_time_for_timeline(rec, tl);
    s.time = (t === undefined) ? null : t;
    const r = h.get_timeline_time_range(rec, tl);
    s.range = r ? {min: r.min, max: r.max} : null;
  }
  return s;
}"""


class CheckFailed(Exception):
    pass


def log(msg: str) -> None:
    print(f"[viewer] {msg}", flush=True)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_open(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


def rerun_binary(explicit: str | None) -> str:
    if explicit:
        return explicit
    try:  # the real binary of the pip package, not the Python wrapper around it
        import rerun_cli  # type: ignore

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.exists():
            return str(exe)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if not found:
        raise SystemExit("screenshot.py: rerun is not installed (pip install rerun-sdk==0.36.3)")
    return found


def fmt_time(t):
    if t is None:
        return "none"
    return f"{t} ({t / 1e9:.3f} s if a duration/timestamp timeline)"


# ---------------------------------------------------------------- image analysis


def load_rgb(png: bytes):
    import numpy as np
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)


def layout(img):
    """The viewport's tab bar: (y_top, x0, x1). rerun 0.36 draws a top panel, then the
    viewport's tab bar (24 px high) between the left and right side panels, which are
    separated from it by 1-px lines (a column unlike both of its neighbours)."""
    h, w, _ = img.shape
    col = img[:, w // 2, 0]
    y_top = 0
    while y_top < 80 and col[y_top] == col[0]:
        y_top += 1
    lines = set()
    for y in (y_top + 2, y_top + 21):  # two rows: a hovered tab may hide one
        row = img[y, :, :].sum(axis=1)
        lines |= {x for x in range(1, w - 1)
                  if abs(row[x] - row[x - 1]) > 20 and abs(row[x] - row[x + 1]) > 20}
    x0 = max([x + 1 for x in lines if x < w // 2], default=0)
    x1 = min([x for x in lines if x > w // 2], default=w)
    return y_top, x0, x1


def is_active_bg(px) -> bool:
    """The active tab's background: white, or the selection blue once clicked."""
    r, g, b = (int(v) for v in px)
    return min(r, g, b) >= 250 or (b - r > 120 and b > 180)


def tab_segments(img):
    """Tabs visible in the tab bar, left to right (dicts x0, x1, active), the bar's
    geometry and the x where titles are cut off at the right."""
    y_top, bx0, bx1 = layout(img)
    bg = img[y_top + 2, bx0:bx1]
    band = img[y_top + 6 : y_top + 20, bx0:bx1]
    ink = (abs(band - bg[None, :, :]).max(axis=2) > 40).any(axis=0)
    active = [is_active_bg(px) for px in bg]
    runs, start, gap, last = [], None, 0, 0
    for x, v in enumerate(list(ink) + [False] * 12):
        if v:
            if start is None:
                start = x
            gap, last = 0, x
        elif start is not None:
            gap += 1
            if gap >= 10:  # word gaps inside a title are ~4 px, gaps between tabs ~16
                runs.append((start, last + 1))
                start = None
    segs = [{"x0": bx0 + a, "x1": bx0 + b, "active": sum(active[a:b]) > (b - a) / 2}
            for a, b in runs if b - a >= 30]  # an icon and a title; buttons are narrower
    # The titles scroll in an area that ends before the buttons on the right of the
    # bar (the ▸ scroll button; ?, eye and maximize when a tab holds a single view).
    right = [bx0 + a for a, b in runs if b - a < 30 and (not segs or bx0 + a > segs[-1]["x1"])]
    clip = (min(right) - 18) if right else bx1
    return segs, (y_top, bx0, bx1), clip


def viewport_box(img):
    y_top, x0, x1 = layout(img)
    return y_top + 24, x0, x1


def colour_counts(img, colours: dict, tol: int = 8, bg=(255, 255, 255)):
    """Per colour, the pixels that are that colour or it alpha-blended over the white
    plot background (alpha 0.55..1: filled bars are drawn at ~0.75), inside the
    viewport (the side panels, top bar and tab bar are left out)."""
    import numpy as np

    y0, x0, x1 = viewport_box(img)
    reg = img[y0:, x0:x1].astype(np.float32) - np.array(bg, np.float32)
    out = {}
    for name, c in colours.items():
        d = np.array(c, np.float32) - np.array(bg, np.float32)
        a = (reg @ d) / float(d @ d)
        res = np.abs(reg - a[..., None] * d).max(axis=2)
        out[name] = int(((a >= 0.55) & (a <= 1.05) & (res <= tol)).sum())
    return out


# ---------------------------------------------------------------- the run


class Run:
    def __init__(self, args):
        self.args = args
        self.out = Path(args.outdir)
        self.t0 = time.monotonic()
        self.deadline = self.t0 + args.timeout + args.tab_timeout * len(args.tab)
        self.server = None
        self.server_log = None
        self.pw = None
        self.ctx = None
        self.page = None
        self.profile = None
        self.console = []
        self.cdp = None
        self.bar_scrolled = False
        self.mouse_at = None
        self.m = {"rrd": str(args.rrd), "timings_s": {}, "shots": {}, "problems": [], "warnings": []}

    def el(self) -> float:
        return round(time.monotonic() - self.t0, 1)

    def mark(self, what: str) -> None:
        self.m["timings_s"][what] = self.el()
        log(f"{self.el():6.1f} s  {what}")

    def left(self) -> float:
        return self.deadline - time.monotonic()

    # -- server
    def start_server(self) -> None:
        exe = rerun_binary(self.args.rerun)
        self.server_log = open(self.out / "rerun-server.log", "wb")
        for attempt in range(3):
            grpc, web = free_port(), free_port()
            cmd = [exe, "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc),
                   "--web-viewer-port", str(web), str(self.args.rrd)]
            env = dict(os.environ, RERUN_ANALYTICS="0")
            self.server = subprocess.Popen(cmd, stdout=self.server_log, stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL, start_new_session=True, env=env)
            until = time.monotonic() + 30
            while time.monotonic() < until and self.server.poll() is None:
                if port_open(grpc) and port_open(web):
                    self.grpc, self.web = grpc, web
                    self.m["server"] = {"cmd": cmd, "pid": self.server.pid}
                    self.mark(f"server up (pid {self.server.pid}, web :{web}, grpc :{grpc})")
                    return
                time.sleep(0.2)
            self.stop_server()
            log(f"server did not come up (attempt {attempt + 1}), see {self.out / 'rerun-server.log'}")
        raise CheckFailed("rerun --serve-web did not start")

    def stop_server(self) -> None:
        p, self.server = self.server, None
        if p is None or p.poll() is not None:
            return
        for sig, wait in ((signal.SIGTERM, 5), (signal.SIGKILL, 5)):
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                return
            try:
                p.wait(wait)
                return
            except subprocess.TimeoutExpired:
                continue

    # -- browser
    def start_browser(self) -> None:
        from playwright.sync_api import sync_playwright

        self.profile = tempfile.mkdtemp(prefix="cfscan-viewer-profile-")
        self.pw = sync_playwright().start()
        self.ctx = self.pw.chromium.launch_persistent_context(
            self.profile,
            executable_path=self.args.chromium,
            headless=True,
            args=CHROMIUM_FLAGS,
            viewport={"width": WIDTH, "height": HEIGHT},
            device_scale_factor=1,
            color_scheme="light",
        )
        self.page = self.ctx.pages[0] if self.ctx.pages else self.ctx.new_page()
        self.page.on("console", self.on_console)
        self.cdp = self.ctx.new_cdp_session(self.page)
        self.cdp.send("Performance.enable")
        # Nothing leaves the machine: fonts, the examples manifest and analytics fail fast.
        self.page.route("**/*", lambda r: r.continue_()
                        if urllib.parse.urlsplit(r.request.url).hostname == "127.0.0.1" else r.abort())
        self.mark(f"browser up ({self.ctx.browser.version if self.ctx.browser else 'chromium'})")

    def on_console(self, msg) -> None:
        t = msg.text
        if msg.type in ("error", "warning") or "WARN" in t[:12] or "ERROR" in t[:12] or "open_url" in t[:40]:
            if "Failed to fetch" in t or "ERR_FAILED" in t:
                return  # the blocked external requests
            self.console.append(f"{self.el():7.1f} {msg.type}: {t[:500]}")

    @staticmethod
    def descendants() -> dict:
        """{pid: start time} of every process below this one."""
        procs = {}
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    f = (d / "stat").read_text().rsplit(")", 1)[1].split()
                    procs[int(d.name)] = (int(f[1]), f[19])
                except (OSError, IndexError):
                    pass
        out, todo = {}, [os.getpid()]
        while todo:
            p = todo.pop()
            for c, (pp, start) in procs.items():
                if pp == p and c not in out:
                    out[c] = start
                    todo.append(c)
        return out

    @staticmethod
    def alive(pid: int, start: str) -> bool:
        try:
            return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[19] == start
        except (OSError, IndexError):
            return False

    def stop_browser(self) -> None:
        server = self.server.pid if self.server else None

        def pgid(p: int):
            try:
                return os.getpgid(p)
            except ProcessLookupError:
                return None

        # the server and its own children are ended with its process group
        tree = {p: s for p, s in self.descendants().items() if server is None or pgid(p) != server}
        for f in (lambda: self.ctx and self.ctx.close(), lambda: self.pw and self.pw.stop()):
            try:
                f()
            except Exception as e:  # noqa: BLE001 - cleanup goes on
                log(f"cleanup: {e}")
        self.ctx = self.pw = None
        # The Playwright driver and the browser processes it started: gone, or killed.
        until = time.monotonic() + 5
        while any(self.alive(p, st) for p, st in tree.items()) and time.monotonic() < until:
            time.sleep(0.2)
        for p, st in tree.items():
            if self.alive(p, st):
                try:
                    os.kill(p, signal.SIGKILL)
                    log(f"cleanup: killed process {p}")
                except ProcessLookupError:
                    pass
        if self.profile:
            # A browser process still there is ours: it runs on our own profile dir.
            until = time.monotonic() + 5
            while self.pids_with(self.profile) and time.monotonic() < until:
                time.sleep(0.2)
            for pid in self.pids_with(self.profile):
                try:
                    os.kill(pid, signal.SIGKILL)
                    log(f"cleanup: killed browser process {pid}")
                except ProcessLookupError:
                    pass
            shutil.rmtree(self.profile, ignore_errors=True)
            self.profile = None

    @staticmethod
    def pids_with(marker: str):
        pids = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit() and int(d.name) != os.getpid():
                try:
                    if marker.encode() in (d / "cmdline").read_bytes():
                        pids.append(int(d.name))
                except OSError:
                    pass
        return pids

    # -- viewer
    def url(self) -> str:
        src = f"rerun+http://127.0.0.1:{self.grpc}/proxy"
        q = urllib.parse.urlencode({"url": src, "renderer": "webgl", "persist": "false", "theme": "light"})
        return f"http://127.0.0.1:{self.web}/?{q}"

    def state(self) -> dict:
        try:
            return self.page.evaluate(STATE_JS)
        except Exception as e:  # noqa: BLE001
            return {"error": str(e)[:200]}

    def move_mouse(self, x: int, y: int) -> None:
        """Move the pointer only if it is elsewhere: each move makes egui draw a frame."""
        if self.mouse_at != (x, y):
            self.page.mouse.move(x, y)
            self.mouse_at = (x, y)

    def shot(self, top: int | None = None):
        """A screenshot (of the top `top` rows only, if given) as (png, array)."""
        self.move_mouse(WIDTH // 2, 8)  # no hover highlight in the tab bar
        clip = {"x": 0, "y": 0, "width": self.page.viewport_size["width"], "height": top} if top else None
        png = self.page.screenshot(timeout=60_000, clip=clip)
        return png, load_rgb(png)

    def script_seconds(self) -> float:
        """Seconds the page's main thread has spent running script (CDP Performance)."""
        m = self.cdp.send("Performance.getMetrics")["metrics"]
        return next(x["value"] for x in m if x["name"] == "ScriptDuration")

    def wait_settled(self, what: str, settle: int, limit: float):
        """Poll until the viewer is idle: it has a recording, its main thread ran script
        for < IDLE of each second over `settle` polls in a row and the screen did not
        change over the last two. The viewer takes in the streamed data over many
        frames, well after the bytes arrived, and its screen can stand still while it
        works, so a still screen alone is no sign of the end. Returns
        (png, img, state, counts, settled)."""
        until = min(self.deadline, time.monotonic() + limit)
        last_png, idle, first_data = None, 0, None
        cpu0, t0 = self.script_seconds(), time.monotonic()
        while True:
            time.sleep(self.args.poll)
            cpu1, t1 = self.script_seconds(), time.monotonic()
            busy = (cpu1 - cpu0) / max(t1 - t0, 1e-3)
            png, img = self.shot()
            st = self.state()
            cpu0, t0 = self.script_seconds(), time.monotonic()  # the poll's own work left out
            if st.get("panicked"):
                raise CheckFailed(f"the viewer crashed: {st.get('panic')}")
            counts = colour_counts(img, self.colours)
            total = sum(counts.values())
            if total >= self.args.min_pixels and first_data is None:
                first_data = self.el()
                self.mark(f"{what}: data colours visible ({total} px)")
            still = png == last_png
            last_png = png
            idle = idle + 1 if (busy < IDLE and st.get("recording")) else 0
            if self.args.verbose:
                log(f"{self.el():6.1f} s  {what}: busy {busy:.2f}, still {still}, {total} px, "
                    f"range {st.get('range')}")
            if idle >= settle and still:
                self.mark(f"{what}: viewer idle, screen still")
                return png, img, st, counts, True
            if time.monotonic() >= until:
                self.m["warnings"].append(f"{what}: the viewer was still busy at the time limit")
                self.mark(f"{what}: time limit, the viewer was still busy (busy {busy:.2f})")
                return png, img, st, counts, False

    def save(self, name: str, png: bytes, img, st: dict, counts: dict, settled: bool) -> None:
        path = self.out / f"{name}.png"
        path.write_bytes(png)
        total = sum(counts.values())
        self.m["shots"][name] = {"png": str(path), "settled": settled, "state": st,
                                 "colour_px": counts, "total_px": total, "at_s": self.el()}
        log(f"{name}: {path}")
        log(f"  state: recording={st.get('recording')} timeline={st.get('timeline')} "
            f"playing={st.get('playing')} time={fmt_time(st.get('time'))} range={st.get('range')}")
        log("  data-colour pixels: " + ", ".join(f"{k}={v}" for k, v in counts.items()) + f" (total {total})")
        if total < self.args.min_pixels:
            self.m["problems"].append(
                f"{name}: no data visible: {total} data-colour pixels < --min-pixels {self.args.min_pixels}")

    def bar(self):
        """(tabs, (y_top, x0, x1), clip) of the tab bar as the screen shows it now."""
        _, img = self.shot(top=BAR_ROWS)
        return tab_segments(img)

    def bar_until(self, done, timeout: float = 30.0):
        """Poll the tab bar until done(tabs) holds and two polls in a row agree (egui
        scrolls smoothly, over frames that take a while here). None at the timeout."""
        until, prev = time.monotonic() + timeout, None
        while time.monotonic() < until:
            time.sleep(0.4)
            tabs = self.bar()[0]
            if done(tabs) and tabs == prev:
                return tabs
            prev = tabs
        return None

    def click_tab(self, n: int) -> None:
        """Make the Nth tab (1-based) of the viewport's tab bar active by clicking its
        title. Unless it is in view, the page is made WIDE_W px wide for a moment, so that the bar
        shows some 30 tabs at once; tabs beyond those are brought into view with a
        horizontal mouse wheel over the bar and counted from the tab clicked last, the
        active one (white, or selection-blue, background). Then back to WIDTH x HEIGHT."""
        if not self.bar_scrolled:  # in view as it is: no need to widen the page
            tabs, (y_top, _, _), clip = self.bar()
            whole = [t for t in tabs if t["x1"] < clip - 8]
            if 1 <= n <= len(whole):
                x, y = (whole[n - 1]["x0"] + whole[n - 1]["x1"]) // 2, y_top + 12
                self.page.mouse.click(x, y)
                self.mouse_at = (x, y)
                if self.bar_until(lambda ts: any(q["active"] and q["x0"] - 4 <= x <= q["x1"] + 4 for q in ts),
                                  timeout=60) is None:
                    raise CheckFailed(f"clicked tab {n} at x={x} but it did not become the active tab")
                log(f"  tab {n}: clicked its title at ({x}, {y})")
                return
        self.page.set_viewport_size({"width": WIDE_W, "height": WIDE_H})
        try:
            tabs = self.bar_until(lambda t: bool(t) and t[-1]["x1"] > WIDTH, timeout=60)
            if tabs is None:
                tabs = self.bar()[0]
                if not tabs:
                    raise CheckFailed("no tab bar found in the viewport")
            self.pick_tab(n)
        finally:
            self.page.set_viewport_size({"width": WIDTH, "height": HEIGHT})
            self.mouse_at = None

    def pick_tab(self, n: int) -> None:
        tabs, (y_top, bx0, bx1), clip = self.bar()
        y = y_top + 12
        if self.bar_scrolled:  # back to the start of the bar, where the count begins
            self.move_mouse((bx0 + bx1) // 2, y)
            self.page.mouse.wheel(-100_000, 0)
            tabs = self.bar_until(lambda t: bool(t)) or tabs
            self.bar_scrolled = False
        base = 1  # the tab number of tabs[0]: the bar starts unscrolled
        for _ in range(50):
            idx = n - base
            if idx < 0:
                raise CheckFailed(f"tab {n}: lost count of the tabs while scrolling")
            whole = [i for i, t in enumerate(tabs) if t["x1"] < clip - 8]  # not cut at the right
            if idx < len(tabs) and (idx in whole or tabs[idx]["x1"] - tabs[idx]["x0"] > 60):
                t = tabs[idx]
                x = (t["x0"] + min(t["x1"], clip)) // 2
                self.page.mouse.click(x, y)
                self.mouse_at = (x, y)
                got = self.bar_until(lambda ts: any(q["active"] and q["x0"] - 4 <= x <= q["x1"] + 4 for q in ts),
                                     timeout=60)
                if got is None:
                    raise CheckFailed(f"clicked tab {n} at x={x} but it did not become the active tab")
                log(f"  tab {n}: clicked its title at ({x}, {y}) in a {WIDE_W} px wide page")
                return
            if len(whole) == len(tabs) and not self.bar_scrolled and clip >= bx1 - 8:
                raise CheckFailed(f"tab {n} does not exist: the viewport has {len(tabs)} tabs")
            if not whole:
                raise CheckFailed(f"tab {n}: no whole tab title in the tab bar")
            anchor = whole[-1]
            anchor_n = base + anchor
            a = tabs[anchor]
            ax = (a["x0"] + a["x1"]) // 2
            self.page.mouse.click(ax, y)  # the anchor becomes the active tab
            self.mouse_at = (ax, y)
            if self.bar_until(lambda ts: any(q["active"] and q["x0"] - 4 <= ax <= q["x1"] + 4 for q in ts),
                              timeout=60) is None:
                raise CheckFailed(f"tab {n}: clicked tab {anchor_n} at x={ax} but it did not become active")
            # Wheel the bar until the anchor is near its left end. egui scrolls less
            # than asked and over several (slow) frames: wheel again what is left.
            ax0, moved = a["x0"], None
            for _ in range(8):
                self.move_mouse((bx0 + bx1) // 2, y)
                self.page.mouse.wheel(max(40, ax0 - bx0 - 30), 0)
                self.bar_scrolled = True
                got = self.bar_until(lambda ts, ax0=ax0: any(q["active"] and q["x0"] < ax0 - 10 for q in ts),
                                     timeout=20)
                if got is None:
                    break  # did not move: the end of the bar
                moved = got
                ax0 = [q["x0"] for q in got if q["active"]][0]
                if ax0 < bx0 + 250:
                    break
            if moved is None:
                raise CheckFailed(f"tab {n} does not exist: the viewport has {base + len(tabs) - 1} tabs")
            tabs = moved
            act = [i for i, t in enumerate(tabs) if t["active"]][0]
            if self.args.verbose:
                log(f"  tab {n}: tab {anchor_n} was at {a['x0']}..{a['x1']}; after the wheel: "
                    + " ".join(f"{q['x0']}..{q['x1']}{'*' if q['active'] else ''}" for q in tabs))
            base = anchor_n - act
        raise CheckFailed(f"tab {n}: gave up scrolling the tab bar")

    def run(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        self.colours = self.args.colours
        self.start_server()
        self.start_browser()
        self.page.goto(self.url(), wait_until="domcontentloaded", timeout=60_000)
        self.mark("page loaded")
        self.page.wait_for_function("() => typeof wasm_bindgen !== 'undefined' && !!wasm_bindgen.WebHandle",
                                    timeout=60_000)
        self.page.evaluate(CAPTURE_HANDLE_JS)
        self.page.wait_for_function("() => !!window.__cfscan_handle", timeout=max(1, self.left()) * 1000)
        self.mark("viewer started")
        png, img, st, counts, settled = self.wait_settled("overview", self.args.settle, self.args.timeout)
        self.save("overview", png, img, st, counts, settled)
        self.m["time_cursor_at_load"] = {"timeline": st.get("timeline"), "time": st.get("time"),
                                         "range": st.get("range")}
        for n in self.args.tab:
            t = time.monotonic()
            self.click_tab(n)
            png, img, st, counts, settled = self.wait_settled(f"tab {n}", 2, self.args.tab_timeout)
            self.m["timings_s"][f"tab {n} switch"] = round(time.monotonic() - t, 1)
            self.save(f"tab-{n}", png, img, st, counts, settled)

    def finish(self) -> None:
        self.stop_browser()
        self.stop_server()
        if self.server_log:
            self.server_log.close()
        self.m["timings_s"]["total"] = self.el()
        (self.out / "browser-console.log").write_text("\n".join(self.console) + "\n")
        (self.out / "measure.json").write_text(json.dumps(self.m, indent=2) + "\n")


def parse_colour(s: str):
    name, _, rgb = s.partition("=")
    r, g, b = (int(v) for v in rgb.split(","))
    return name, (r, g, b)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--tab", type=int, action="append", default=[],
                    help="also screenshot the Nth tab of the viewport (1 = first); repeatable")
    ap.add_argument("--timeout", type=float, default=300,
                    help="seconds for the viewer to load the recording (default 300)")
    ap.add_argument("--tab-timeout", type=float, default=90,
                    help="seconds for each tab to draw after its click (default 90)")
    ap.add_argument("--min-pixels", type=int, default=200,
                    help="data-colour pixels a screenshot needs (default 200)")
    ap.add_argument("--colour", dest="colour_list", action="append", type=parse_colour, default=[],
                    metavar="NAME=R,G,B", help="data colour to count (default: the review colours)")
    ap.add_argument("--settle", type=int, default=3,
                    help="idle polls in a row that mean 'loaded' (default 3)")
    ap.add_argument("--poll", type=float, default=2.0, help="seconds between polls (default 2)")
    ap.add_argument("-v", "--verbose", action="store_true", help="print every poll")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--rerun", default=None, help="rerun binary (default: the pip package's)")
    args = ap.parse_args()
    args.colours = dict(args.colour_list) or DEFAULT_COLOURS
    if not args.rrd.is_file():
        print(f"screenshot.py: {args.rrd} is not a file", file=sys.stderr)
        return 2
    if not os.access(args.chromium, os.X_OK):
        print(f"screenshot.py: no chromium at {args.chromium} (run .ci/viewer/install.sh)", file=sys.stderr)
        return 2
    if any(n < 1 for n in args.tab):
        print("screenshot.py: --tab counts from 1", file=sys.stderr)
        return 2

    def on_signal(sig, _frame):
        raise SystemExit(128 + sig)

    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, on_signal)

    def on_alarm(_sig, _frame):
        raise CheckFailed(f"hard time limit of {hard} s reached")

    hard = int(args.timeout + args.tab_timeout * len(args.tab) + 120)
    signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(hard)  # a hung browser call cannot outlive this

    r = Run(args)
    rc = 0
    try:
        r.run()
    except CheckFailed as e:
        r.m["problems"].append(str(e))
    except Exception as e:  # noqa: BLE001 - reported as a failed check, after cleanup
        r.m["problems"].append(f"{type(e).__name__}: {e}")
    finally:
        signal.alarm(0)
        r.finish()
    for w in r.m["warnings"]:
        print(f"WARNING: {w}", flush=True)
    if r.m["problems"]:
        for p in r.m["problems"]:
            print(f"FAILED: {p}", flush=True)
        rc = 1
    else:
        log(f"ok: data visible in {', '.join(r.m['shots'])} ({r.m['timings_s']['total']} s)")
    return rc


if __name__ == "__main__":
    sys.exit(main())
