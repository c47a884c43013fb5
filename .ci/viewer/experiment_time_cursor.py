#!/usr/bin/env python3
"""Where does rerun 0.36's web viewer put the time cursor when a file loads?

usage: experiment_time_cursor.py OUTDIR [VARIANT ...]

Writes one tiny .rrd per blueprint variant (timeline `t`, a duration, with data from
-10 s to +20 s; a TimeSeriesView and a Spatial2DView whose point sits at x = t), opens
each in the real web viewer with screenshot.py's machinery and prints the viewer's
time cursor, play state and time range once it has loaded (OUTDIR/VARIANT.png).
Variant `links` has a markdown TextDocument with links to entities: each link is
clicked and what the viewer opened (its "Opening URL" debug line), and the cursor,
are recorded (OUTDIR/links/links-K.png shows the selection panel).
"""

from __future__ import annotations

import json
import sys
import time
import urllib.parse
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

sys.path.insert(0, str(Path(__file__).parent))
import screenshot as S  # noqa: E402

T = np.round(np.arange(-10.0, 20.0 + 1e-9, 0.1), 6)
SEL = rr.datatypes.AbsoluteTimeRange(min=rr.datatypes.TimeInt(seconds=-1.0), max=rr.datatypes.TimeInt(seconds=1.0))
LINE = (20, 90, 200)


def views(series_view=None):
    return rrb.Horizontal(
        series_view or rrb.TimeSeriesView(origin="/series", name="series"),
        rrb.Spatial2DView(origin="/scene", name="scene"),
    )


MARKDOWN = """# links

1. [entity series](recording://series)
2. [entity /scene/points](recording:///scene/points)
3. [instance scene/points[#0]](recording://scene/points[#0])
4. [component series:Scalars:scalars](recording://series:Scalars:scalars)
5. [entity + when](recording://series#when=t@0s)
6. [fragment only](#selection=/series&when=t@0s)
7. [entity scene](recording://scene)
"""

VARIANTS = {
    "a_default": lambda: rrb.Blueprint(views()),
    "b_paused": lambda: rrb.Blueprint(views(), rrb.TimePanel(timeline="t", play_state="paused")),
    "c_paused_selection": lambda: rrb.Blueprint(
        views(), rrb.TimePanel(timeline="t", play_state="paused", time_selection=SEL)),
    "d1_paused_selection_loop": lambda: rrb.Blueprint(
        views(), rrb.TimePanel(timeline="t", play_state="paused", time_selection=SEL, loop_mode="selection")),
    "d2_playing_selection_loop": lambda: rrb.Blueprint(
        views(), rrb.TimePanel(timeline="t", play_state="playing", time_selection=SEL, loop_mode="selection")),
    "d3_following": lambda: rrb.Blueprint(views(), rrb.TimePanel(timeline="t", play_state="following")),
    # the viewer URL's #when= (not the blueprint): see URL_FRAGMENTS
    "d4_url_when": lambda: rrb.Blueprint(views(), rrb.TimePanel(timeline="t", play_state="paused")),
    "e_legend_axis": lambda: rrb.Blueprint(
        rrb.Horizontal(
            rrb.TimeSeriesView(origin="/series", name="legend off, -2..+2 s",
                               plot_legend=rrb.PlotLegend(visible=False),
                               axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(
                                   start=rrb.TimeRangeBoundary.absolute(seconds=-2.0),
                                   end=rrb.TimeRangeBoundary.absolute(seconds=2.0)))),
            rrb.TimeSeriesView(origin="/series", name="cursor -5..+1 s",
                               axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(
                                   start=rrb.TimeRangeBoundary.cursor_relative(seconds=-5.0),
                                   end=rrb.TimeRangeBoundary.cursor_relative(seconds=1.0)))),
        ),
        rrb.TimePanel(timeline="t", play_state="paused")),
    "links": lambda: rrb.Blueprint(
        rrb.Horizontal(rrb.TextDocumentView(origin="/notes", name="notes"), views()),
        rrb.TimePanel(timeline="t", play_state="paused")),
}
URL_FRAGMENTS = {"d4_url_when": "#when=t@0s"}


def write_rrd(name: str, path: Path) -> None:
    rec = rr.RecordingStream(f"cursor-{name}")
    rec.save(str(path), default_blueprint=VARIANTS[name]())
    tcol = rr.TimeColumn("t", duration=T)
    rec.send_columns("series", indexes=[tcol], columns=rr.Scalars.columns(scalars=np.sin(T / 3)))
    rec.log("series", rr.SeriesLines(colors=[LINE], names=["sin(t/3)"]), static=True)
    pos = np.stack([T, np.zeros_like(T)], axis=1)
    rec.send_columns("scene/points", indexes=[tcol], columns=rr.Points2D.columns(positions=pos).partition([1] * len(T)))
    rec.log("scene/points", rr.Points2D.from_fields(radii=0.8, colors=[(230, 120, 20)]), static=True)
    rec.log("scene/frame", rr.Boxes2D(mins=[-10, -3], sizes=[30, 6], colors=[(30, 140, 60)]), static=True)
    if name == "links":
        rec.log("notes", rr.TextDocument(MARKDOWN, media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()


class Exp(S.Run):
    fragment = ""

    def url(self) -> str:
        src = f"rerun+http://127.0.0.1:{self.grpc}/proxy{self.fragment}"
        q = urllib.parse.urlencode({"url": src, "renderer": "webgl", "persist": "false", "theme": "light"})
        return f"http://127.0.0.1:{self.web}/?{q}"

    def run(self) -> None:
        super().run()  # overview.png + state
        if self.args.name == "links":
            self.click_links()
        elif self.args.name.startswith("d2"):
            time.sleep(3)
            self.m["later_state"] = self.state()

    def click_links(self) -> None:
        """Click each line of the markdown list. rerun draws links like the text around
        them (underlined on hover), so the lines are found as rows of dark text. The
        first click into a view selects the view: the heading is clicked first."""
        _, img = self.shot()
        y0, x0, x1 = S.viewport_box(img)
        reg = img[y0 : y0 + 400, x0 : x0 + 300]
        ink = (reg.mean(axis=2) < 120).sum(axis=1) > 2
        lines, start = [], None
        for i, v in enumerate(list(ink) + [False]):
            if v and start is None:
                start = i
            elif not v and start is not None:
                if i - start >= 5:  # not an underline or a bracket's tail
                    lines.append((start, i - 1))
                start = None
        self.m["links"] = []
        for k, (a, b) in enumerate(lines):
            xs = (reg[a : b + 1].mean(axis=2) < 120).any(axis=0).nonzero()[0]
            x = int(x0 + xs.min() + 25) if k else int(x0 + xs.min() + 5)  # past "1. "
            y = int(y0 + (a + b) // 2)
            n0 = len(self.console)
            self.page.mouse.click(x, y)
            self.mouse_at = (x, y)
            time.sleep(4)
            png, _ = self.shot()
            (self.out / f"links-{k}.png").write_bytes(png)
            st = self.state()
            opened = [c for c in self.console[n0:] if "open_url" in c]
            self.m["links"].append({"line": k, "at": [x, y], "time": st.get("time"), "opened": opened})
            S.log(f"line {k} at ({x}, {y}): time={st.get('time')} opened={opened} -> links-{k}.png")


def main() -> int:
    out = Path(sys.argv[1])
    names = sys.argv[2:] or list(VARIANTS)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for name in names:
        rrd = out / f"{name}.rrd"
        write_rrd(name, rrd)
        sys.argv = ["screenshot.py", str(rrd), str(out / name), "--colour", "line=20,90,200",
                    "--min-pixels", "50", "--timeout", "240"]
        ap_args = S_parse()
        ap_args.name = name
        r = Exp(ap_args)
        r.fragment = URL_FRAGMENTS.get(name, "")
        try:
            r.run()
        except Exception as e:  # noqa: BLE001
            r.m["problems"].append(f"{type(e).__name__}: {e}")
        finally:
            r.finish()
        st = r.m["shots"].get("overview", {}).get("state", {})
        results[name] = {"time_s": None if st.get("time") is None else st["time"] / 1e9,
                         "playing": st.get("playing"), "timeline": st.get("timeline"),
                         "range_s": st.get("range") and [st["range"]["min"] / 1e9, st["range"]["max"] / 1e9],
                         "later": r.m.get("later_state"), "links": r.m.get("links"),
                         "problems": r.m["problems"], "load_s": r.m["timings_s"]}
        print(f"== {name}: {json.dumps(results[name]['time_s'])} s, playing={st.get('playing')}, "
              f"range={results[name]['range_s']}", flush=True)
        rrd.unlink()
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    return 0


def S_parse():
    """screenshot.py's own argument parsing, from sys.argv."""
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("rrd", type=Path)
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--colour", dest="colour_list", action="append", type=S.parse_colour, default=[])
    ap.add_argument("--min-pixels", type=int, default=50)
    ap.add_argument("--timeout", type=float, default=240)
    a = ap.parse_args()
    a.colours = dict(a.colour_list)
    a.tab, a.tab_timeout, a.settle, a.poll, a.verbose = [], 60, 3, 2.0, False
    a.chromium, a.rerun = "/usr/bin/chromium", None
    return a


if __name__ == "__main__":
    sys.exit(main())
