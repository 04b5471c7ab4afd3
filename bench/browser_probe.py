"""What the benchmark injects into the browser page: counters of the page's updates and renders,
and a reader of its CPU profile (``bench.dashboard --browser``)."""

from __future__ import annotations

import sys

COUNT_JS = """() => {
  // textContent of one cached node (no layout); found again if React replaced it
  const find = () =>
    [...document.querySelectorAll("p")].find(p => /^t = [0-9.]+ s/.test(p.textContent));
  window.__updates = 0; window.__frames = 0; let el = null, last = "";
  // the longest frames (ms): a frame longer than the refresh period shows two refreshes as one
  window.__long_frames = []; let f_at = performance.now();
  const frame = (at) => {
    window.__frames += 1;
    if (at - f_at > 100) window.__long_frames.push(Math.round(at - f_at));
    f_at = at; requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
  const look = () => {
    if (!el || !el.isConnected) el = find();
    const text = el ? el.textContent.slice(0, 16) : "";
    if (text !== last) { last = text; window.__updates += 1; }
  };
  // every DOM change is looked at as it happens (a poll alone misses two changes within it)
  new MutationObserver(look).observe(document.body,
    { subtree: true, childList: true, characterData: true });
  setInterval(look, 5);
}"""


#: Before the page loads: count the scene's renders (three.js clears the canvas once per render;
#: viser renders on demand, and for a few frames after each change).
RENDERS_JS = """
window.__renders = 0;
for (const C of [window.WebGLRenderingContext, window.WebGL2RenderingContext]) {
  if (!C) continue;
  const clear = C.prototype.clear;
  C.prototype.clear = function (mask) {
    if (mask & this.COLOR_BUFFER_BIT && this.canvas.isConnected) window.__renders += 1;
    return clear.call(this, mask);
  };
}
"""


def print_js_profile(profile: dict, top: int = 25) -> None:
    """Self time per function of a CDP CPU profile, to stderr (``SWARM_TWIN_PROFILE_JS=1``)."""
    from collections import Counter

    hits: Counter = Counter()
    for node in profile["nodes"]:
        f = node["callFrame"]
        where = f"{f['functionName'] or '(anon)'} {f['url'].rsplit('/', 1)[-1]}:{f['lineNumber']}"
        hits[where] += node.get("hitCount", 0)
    total = sum(hits.values()) or 1
    for where, n in hits.most_common(top):
        print(f"{100 * n / total:5.1f} %  {where}", file=sys.stderr)
