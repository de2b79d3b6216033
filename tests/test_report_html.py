"""report.html: the report's Markdown as one page, videos inline, nothing from the network; checked in Chromium."""

import html
import html.parser
import json
import re
import shutil
import subprocess
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from pgmj.study import html as report_html

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

CHECK_SCRIPT = """
<script>
window.addEventListener('load', () => {
  const media = [...document.querySelectorAll('video')];
  const settle = media.map(v => new Promise(done => {
    if (v.readyState >= 1) return done();
    v.addEventListener('loadedmetadata', done); v.addEventListener('error', done);
    const s = v.querySelector('source'); if (s) s.addEventListener('error', done);
  }));
  Promise.all(settle).then(() => {
    const images = [...document.images].map(i => i.complete && i.naturalWidth > 0);
    const videos = media.map(v => v.readyState >= 1 && v.videoWidth > 0);
    const out = document.createElement('pre'); out.id = 'pgmj-check';
    out.textContent = JSON.stringify({images, videos});
    document.body.appendChild(out);
  });
});
</script>
"""


def _small_report(folder: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(2, 1.5))
    axes.plot([0, 1, 2], [0, 1, 0])
    figure.savefig(folder / "curves.png")
    plt.close(figure)
    frames = np.zeros((8, 48, 64, 3), np.uint8)
    frames[:, 10:30, 20:40] = 200
    (folder / "videos").mkdir()
    iio.imwrite(folder / "videos" / "cartpole.mp4", frames, fps=10, codec="libx264", macro_block_size=16)
    iio.imwrite(folder / "videos" / "car.gif", frames, duration=100)
    (folder / "table.csv").write_text("a,b\n1,2\n")
    report = folder / "report.md"
    report.write_text("\n".join([
        "# pgmj study: tiny", "", "## Summary", "", "| question | verdict | figure | section |", "|---|---|---|---|",
        "| Does it train? | 3 of 3 solved | [curves.png](curves.png) | [Training](#training) |", "",
        "## Training", "",
        "| agent | median | 95% CI |", "|---|---|---|", "| ppo | 135 | 120–150 |", "",
        "![curves](curves.png)", "",
        "- [cart-pole, 500 steps, return 500](videos/cartpole.mp4)",
        "- ![car](videos/car.gif)", "", "[the table](table.csv), [back to training](#training)", "",
        "<details><summary>the check's output</summary>", "", "```text", "## Tyre: slip", "```", "", "</details>", ""]))
    return report


class _Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.targets, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids.add(attrs["id"])
        for key in ("href", "src"):
            if key in attrs:
                self.targets.append(attrs[key])


def test_page_has_videos_inline_no_network_and_no_broken_link(tmp_path):
    page = report_html.write(_small_report(tmp_path))
    text = page.read_text()
    assert '<video controls' in text and 'src="videos/cartpole.mp4"' in text
    assert '<img alt="car" src="videos/car.gif"' in text and text.count("<table>") == 2
    assert '<a href="curves.png">curves.png</a>' in text and '<a href="#training">Training</a>' in text  # the Summary
    assert "<h2" not in text.split("<details>")[1] and "## Tyre: slip" in text  # a check's headings stay its text
    assert not re.search(r"(src|href)=\"(https?:)?//", text), "the page must fetch nothing from the network"
    links = _Links()
    links.feed(text)
    assert links.targets
    for target in links.targets:
        path, _, fragment = target.partition("#")
        if path:
            assert (tmp_path / path).is_file(), f"broken link {target}"
        if fragment:
            assert fragment in links.ids, f"broken anchor {target}"


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium)")
def test_every_image_and_video_loads_in_headless_chromium(tmp_path):
    page = report_html.write(_small_report(tmp_path))
    checked = page.with_name("checked.html")
    checked.write_text(page.read_text().replace("</body>", CHECK_SCRIPT + "</body>"))
    result = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                             "--disable-background-networking", "--disable-component-update", "--disable-sync",
                             "--disable-quic", f"--user-data-dir={tmp_path / 'profile'}",
                             "--allow-file-access-from-files", "--autoplay-policy=no-user-gesture-required",
                             "--virtual-time-budget=15000", "--dump-dom", checked.as_uri()],
                            capture_output=True, text=True, timeout=120)
    match = re.search(r'<pre id="pgmj-check">(.*?)</pre>', result.stdout)
    assert match, f"the check script did not finish\n{result.stderr[-2000:]}"
    loaded = json.loads(html.unescape(match.group(1)))
    assert loaded["images"] == [True, True], loaded
    assert loaded["videos"] == [True], loaded
