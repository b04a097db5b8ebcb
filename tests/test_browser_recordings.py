"""The static Meshcat recordings, opened offline in a real browser (headless Chromium via Playwright).

For each main scenario the test makes a short recording with ``run_scenario(..., record=FILE)`` (the
path ``cimpc run --record`` takes), opens the HTML file offline, waits for Meshcat's scene and its
animation, pauses the animation player and seeks it to two times, and checks on screenshots of the
canvas that (1) the canvas is not blank and (2) pixels of the robot's own colours (read from its
model file) are there and move between the two times.  Screenshots are saved as artefacts under
``$CIMPC_ARTIFACTS/screenshots`` (default ``<repo>/out/screenshots``).

Needs Chromium (Debian's ``chromium``; ``.ci/run`` installs it) and the ``playwright`` package of the
test extra, pointed at the system browser (no browser download).  Without them the test skips,
unless ``CIMPC_REQUIRE_BROWSER=1`` (set by ``.ci/run``) makes a missing browser a failure.
"""

from __future__ import annotations

import colorsys
import io
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",  # software WebGL without a GPU
]
VIEWPORT = {"width": 640, "height": 480}

# scenario, simulated seconds, two animation times (s) to compare
CASES = [
    ("pushbot-push", 1.5, (0.2, 1.2)),  # upright, then leaning on the wall after the push at 0.4 s
    ("hopper-in-place", 1.0, (0.05, 0.55)),  # standing, then in flight
    ("hopper3d-forward", 1.0, (0.0, 0.4)),  # standing, then in flight (3-D view)
    ("quadruped-forward", 1.0, (0.0, 0.9)),  # trotting forward
    ("biped-walk", 1.2, (0.0, 0.6)),  # walking: the swing leg moves
    ("hopper-parkour", 3.6, (1.6, 3.45)),  # on the top tread, then in the front flip
]


def _chromium() -> str | None:
    exe = os.environ.get("CIMPC_CHROMIUM")
    if exe:
        return exe if Path(exe).is_file() else None
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _need_browser():
    """(playwright.sync_api, chromium path), or skip (fail when CIMPC_REQUIRE_BROWSER=1)."""
    required = os.environ.get("CIMPC_REQUIRE_BROWSER", "") not in ("", "0")
    exe = _chromium()
    reason = None
    try:
        import playwright.sync_api as pw
    except ImportError:
        pw, reason = None, "the playwright package is not installed (pip install '.[test]')"
    if reason is None and exe is None:
        reason = "no Chromium found (apt-get install chromium, or set CIMPC_CHROMIUM)"
    if reason is not None:
        if required:
            pytest.fail(f"CIMPC_REQUIRE_BROWSER is set but {reason}")
        pytest.skip(reason)
    return pw, exe


def artefact_dir() -> Path:
    """Where the screenshots go: ``$CIMPC_ARTIFACTS/screenshots`` (default ``<repo>/out/screenshots``)."""
    root = Path(os.environ.get("CIMPC_ARTIFACTS", REPO / "out"))
    out = root / "screenshots"
    out.mkdir(parents=True, exist_ok=True)
    return out


def robot_hues(model_file: Path, min_saturation: float = 0.6) -> list[float]:
    """Hues of the saturated ``<diffuse>`` colours of a model file (the robot's own colours)."""
    colours = [tuple(float(c) for c in rgba.split()[:3])
               for rgba in re.findall(r"<diffuse>\s*([^<]+)</diffuse>", model_file.read_text())]
    return robot_hues_of(colours, min_saturation)


def robot_hues_of(colours, min_saturation: float = 0.6) -> list[float]:
    """Hues of the colours (r, g, b in [0, 1]) whose saturation is at least ``min_saturation``."""
    hues = {round(h, 3) for h, s, _ in (colorsys.rgb_to_hsv(*c) for c in colours) if s >= min_saturation}
    return sorted(hues)


def robot_mask(img: np.ndarray, hues, tol: float = 0.03) -> np.ndarray:
    """Pixels of ``img`` (H, W, 3 in [0, 1]) that are saturated and within ``tol`` of one of ``hues``."""
    mx, mn = img.max(axis=2), img.min(axis=2)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    d = np.maximum(mx - mn, 1e-9)
    hue = np.where(mx == r, ((g - b) / d) % 6, np.where(mx == g, (b - r) / d + 2, (r - g) / d + 4)) / 6.0
    near = np.zeros(img.shape[:2], dtype=bool)
    for h in hues:
        dh = np.abs(hue - h)
        near |= np.minimum(dh, 1 - dh) < tol
    return near & (sat > 0.45) & (mx > 0.2)


def _decode(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float) / 255.0


@pytest.fixture(scope="module")
def browser():
    pw, exe = _need_browser()
    with pw.sync_playwright() as p, tempfile.TemporaryDirectory(prefix="cimpc-chromium-") as profile:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=exe, headless=True, args=CHROMIUM_ARGS,
                                                   viewport=VIEWPORT, offline=True)
        # offline: any request that is not the file itself (or an inline data: URL) is refused
        ctx.route("**/*", lambda route: route.continue_() if route.request.url.startswith(("file:", "data:"))
                  else route.abort())
        yield ctx
        ctx.close()


def record(name: str, duration: float, path: Path):
    """A short run of scenario ``name`` on the LcpSimulator, recorded to the static HTML ``path``."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from cimpc_drake.diagrams import SCENARIOS, run_scenario

    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    sc = SCENARIOS[name](plant="lcp", meshcat=meshcat)
    run_scenario(sc, duration, record=str(path))
    return sc


def shoot(page, t: float) -> bytes:
    """Pause the recording's animation player at ``t`` seconds and screenshot the canvas."""
    page.evaluate("(t) => { viewer.animator.pause(); viewer.animator.seek(t); viewer.set_dirty(); }", t)
    # two animation frames: Meshcat's own frame loop renders the dirty scene in the first
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    page.wait_for_timeout(50)
    return page.locator("#meshcat-pane canvas").screenshot()


@pytest.mark.parametrize("name,duration,times", CASES, ids=[c[0] for c in CASES])
def test_recording_in_browser(browser, tmp_path, name, duration, times):
    from cimpc_drake.robots import get_robot

    html = tmp_path / f"{name}.html"
    sc = record(name, duration, html)
    assert html.stat().st_size > 100_000, "the static HTML is missing Meshcat's viewer"
    page = browser.new_page()
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(html.as_uri())
    # the scene is in when the recording's animation has been loaded into the player
    page.wait_for_function("() => window.viewer && viewer.animator && viewer.animator.actions.length > 0",
                           timeout=60_000)
    anim_duration = page.evaluate("() => viewer.animator.duration")
    assert anim_duration == pytest.approx(duration, abs=0.1), "the animation does not span the run"
    page.evaluate("() => { const g = document.querySelector('.dg.main'); if (g) g.style.display = 'none'; }")
    hues = robot_hues(get_robot(sc.reference.robot).model_path)
    assert hues, "no robot colours in the model file"
    out = artefact_dir()
    imgs, masks = [], []
    for k, t in enumerate(times):
        png = shoot(page, t)
        (out / f"{name}_t{k}.png").write_bytes(png)
        img = _decode(png)
        imgs.append(img)
        masks.append(robot_mask(img, hues))
    page.close()
    assert not errors, f"JavaScript errors: {errors}"
    for img, t in zip(imgs, times):
        assert not is_blank(img), f"the canvas looks blank at t = {t} s"
    counts = [int(m.sum()) for m in masks]
    assert min(counts) > 100, f"too few robot-coloured pixels: {counts}"
    moved_px, changed = motion(*masks)
    with open(out / f"{name}.json", "w") as fh:
        json.dump({"scenario": name, "times_s": list(times), "robot_pixels": counts,
                   "centroid_moved_px": round(moved_px, 1), "pixels_changed": round(changed, 3)}, fh)
        fh.write("\n")
    assert moved_px > 5.0 and changed > 0.2, \
        f"the robot did not move on screen between t = {times[0]} and {times[1]} s " \
        f"(centroid moved {moved_px:.1f} px, {changed:.0%} of its pixels changed)"


def is_blank(img: np.ndarray) -> bool:
    """True for a canvas of (nearly) one colour: low contrast or only a handful of colours."""
    return bool(img.std() < 0.05 or len(np.unique((img * 15).round().reshape(-1, 3), axis=0)) <= 8)


def motion(m0: np.ndarray, m1: np.ndarray) -> tuple[float, float]:
    """(distance in px between the masks' centroids, changed pixels / the larger mask's size)."""
    moved = float(np.linalg.norm(np.argwhere(m1).mean(axis=0) - np.argwhere(m0).mean(axis=0)))
    return moved, float(np.logical_xor(m0, m1).sum() / max(m0.sum(), m1.sum()))


def test_checks_reject_blank_and_still_pictures():
    """The picture checks themselves: a blank canvas is blank, a still robot does not move, a moved one does."""
    h, w = 120, 160
    white = np.ones((h, w, 3))
    assert is_blank(white) and is_blank(np.zeros((h, w, 3)))
    scene = white.copy()
    scene[90:, :] = (0.15, 0.17, 0.15)  # ground
    scene[40:60, 30:60] = (0.2, 0.4, 0.8)  # a blue body
    scene[60:90, 44:46] = (0.95, 0.55, 0.15)  # an orange leg
    scene[5:15, ::7] = (0.3, 0.3, 0.3)
    scene[20:30, ::3] *= np.linspace(0.4, 1.0, scene[20:30, ::3].shape[1])[None, :, None]
    assert not is_blank(scene)
    hues = robot_hues_of([(0.2, 0.4, 0.8), (0.95, 0.55, 0.15), (0.5, 0.5, 0.5)])
    assert len(hues) == 2  # the grey is not a robot colour
    m0 = robot_mask(scene, hues)
    assert m0.sum() == 20 * 30 + 30 * 2 and not m0[95, 10]  # body and leg, not the ground
    assert motion(m0, m0) == (0.0, 0.0)
    moved = np.roll(m0, 12, axis=1)
    d, changed = motion(m0, moved)
    assert d == pytest.approx(12.0) and changed > 0.2
