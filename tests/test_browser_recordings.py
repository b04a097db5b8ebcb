"""The static Meshcat recordings, opened offline in a real browser (headless Chromium via Playwright).

For each main scenario the test makes a short recording with ``run_scenario(..., record=FILE)`` (the
path ``cimpc run --record`` takes), opens the HTML file offline, waits for Meshcat's scene and its
animation, pauses the animation player and seeks it to two times, and checks on screenshots of the
canvas that (1) the canvas is not blank and (2) pixels of the robot's own colours (read from its
model file) are there and move between the two times.  The Go1, whose silver and dark grey visuals
the hue mask cannot tell from the background, is found against a plate instead (the same view with the
robot hidden), and its push's red arrow is checked (``test_go1_recording_in_browser``).  Screenshots are saved as artefacts under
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


# ----------------------------------------------------------------------------------- the Go1
# The full Go1 of go1-trot (MultibodyPlant, sensors, Kalman filter, CI-MPC, force controller), pushed
# sideways at GO1_PUSH s. Its visuals are unsaturated (models/go1/go1.urdf: "silver" 0.70 0.75 0.84 and
# "dark" 0.15 0.15 0.15), close to Meshcat's grey background, so the hue mask above cannot see them.
# The robot's pixels are found instead against a plate: the same page at the same animation time with
# the Go1's subtree (/drake/visualizer/go1) hidden; what differs from the plate is the robot.
GO1_DURATION = 1.5
GO1_PUSH = 0.5  # a 3 N·s push to the left, spread over 0.1 s
GO1_TIMES = (0.3, 1.2)  # trotting before the push; trotting, displaced, after it
GO1_PUSH_SHOT = GO1_PUSH + 0.05  # the push's red arrow on screen


def record_go1(path: Path):
    """A short go1-trot run on the full Diagram (--plant drake, estimator on), one push, recorded."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.go1 import build_go1, push_schedule

    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    sc = build_go1(motion="go1_trot", name="go1-trot", plant="drake", meshcat=meshcat, duration=GO1_DURATION,
                   pushes=push_schedule("trot", size=3.0, start=GO1_PUSH, interval=1.0, duration=GO1_DURATION))
    res = run_scenario(sc, GO1_DURATION, record=str(path))
    return sc, res


def plate_mask(img: np.ndarray, plate: np.ndarray, tol: float = 0.06) -> np.ndarray:
    """Pixels of ``img`` that differ from ``plate`` (the same view without the robot) by more than ``tol``
    in some channel: the robot's own pixels, whatever its colours."""
    return np.abs(img - plate).max(axis=2) > tol


def set_go1_visible(page, visible: bool) -> None:
    page.evaluate("(v) => { viewer.scene_tree.find(['drake', 'visualizer', 'go1']).object.visible = v;"
                  " viewer.set_dirty(); }", visible)


def test_go1_recording_in_browser(browser, tmp_path):
    html = tmp_path / "go1-trot.html"
    sc, res = record_go1(html)
    assert res.success, res.failure_reason
    assert html.stat().st_size > 100_000, "the static HTML is missing Meshcat's viewer"
    page = browser.new_page()
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(html.as_uri())
    page.wait_for_function("() => window.viewer && viewer.animator && viewer.animator.actions.length > 0",
                           timeout=60_000)
    assert page.evaluate("() => viewer.animator.duration") == pytest.approx(GO1_DURATION, abs=0.1)
    page.evaluate("() => { const g = document.querySelector('.dg.main'); if (g) g.style.display = 'none'; }")
    assert page.evaluate("() => viewer.scene_tree.find(['drake', 'visualizer', 'go1']).children !== undefined"
                         " && Object.keys(viewer.scene_tree.find(['drake', 'visualizer', 'go1']).children)"
                         ".length") > 0, "no Go1 in the scene"
    out = artefact_dir()
    times = (*GO1_TIMES, GO1_PUSH_SHOT)
    imgs, plates = [], []
    for k, t in enumerate(times):
        png = shoot(page, t)
        (out / f"go1-trot_t{k}.png").write_bytes(png)
        imgs.append(_decode(png))
    set_go1_visible(page, False)
    for k, t in enumerate(times):
        png = shoot(page, t)
        (out / f"go1-trot_t{k}_plate.png").write_bytes(png)
        plates.append(_decode(png))
    set_go1_visible(page, True)
    page.close()
    assert not errors, f"JavaScript errors: {errors}"
    figs = go1_picture_checks(imgs[:2], plates[:2], imgs[2], plates[2], plates[0])
    with open(out / "go1-trot.json", "w") as fh:
        json.dump({"scenario": "go1-trot", "times_s": list(times), **figs}, fh)
        fh.write("\n")
    assert not figs["failures"], figs["failures"]
    # negative controls on the real screenshots: a still page (one time twice) and the page without the
    # robot (the plates) fail the checks
    still = go1_picture_checks([imgs[0], imgs[0]], [plates[0], plates[0]], imgs[2], plates[2], plates[0])
    assert any("did not move" in f for f in still["failures"]), still
    empty = go1_picture_checks(plates[:2], plates[:2], imgs[2], plates[2], plates[0])
    assert any("too few robot pixels" in f for f in empty["failures"]), empty


def go1_picture_checks(imgs, plates, push_img, push_plate, quiet_plate) -> dict:
    """The Go1's picture checks: the canvas is not blank, the robot (pixels differing from the plate)
    covers at least 300 px at both times and moves between them (its centroid by more than 3 px, more
    than 20 % of its pixels changed), and the push's red arrow is on screen during the push (more than
    100 red pixels) and not before it (fewer than 20). ``figures["failures"]``: what did not hold."""
    fails = []
    for k, img in enumerate(imgs):
        if is_blank(img):
            fails.append(f"the canvas looks blank at the time {k}")
    masks = [plate_mask(i, p) for i, p in zip(imgs, plates)]
    counts = [int(m.sum()) for m in masks]
    figs = {"robot_pixels": counts}
    if min(counts) < 300:
        fails.append(f"too few robot pixels (differing from the plate): {counts}")
    else:
        moved_px, changed = motion(*masks)
        figs.update(centroid_moved_px=round(moved_px, 1), pixels_changed=round(changed, 3))
        if not (moved_px > 3.0 and changed > 0.2):
            fails.append(f"the Go1 did not move on screen (centroid moved {moved_px:.1f} px, "
                         f"{changed:.0%} of its pixels changed)")
    red = [int(robot_mask(p, [0.0]).sum()) for p in (quiet_plate, push_plate)]
    figs["push_arrow_pixels"] = {"before": red[0], "during": red[1]}
    if not (red[1] > 100 and red[0] < 20):
        fails.append(f"the push's red arrow is not drawn during the push only (red pixels {red})")
    if is_blank(push_img):
        fails.append("the canvas looks blank during the push")
    figs["failures"] = fails
    return figs


def test_go1_checks_reject_still_and_empty_pictures():
    """The Go1 checks fail on a still robot, on a picture without the robot, on a blank canvas and
    without the push's arrow; they pass on a robot that moves and an arrow during the push only."""
    h, w = 120, 160
    plate = np.full((h, w, 3), 0.72)
    plate[60:, :] = (0.58, 0.64, 0.58)  # ground
    plate[5:15, ::7] = (0.3, 0.3, 0.3)  # grid lines
    plate[20:30, ::3] *= np.linspace(0.4, 1.0, plate[20:30, ::3].shape[1])[None, :, None]
    silver, dark = (0.70, 0.75, 0.84), (0.15, 0.15, 0.15)

    def robot(dx):
        img = plate.copy()
        img[40:55, 30 + dx:70 + dx] = silver  # the trunk: close to the background's grey
        img[55:75, 34 + dx:37 + dx] = dark
        img[55:75, 64 + dx:67 + dx] = dark
        return img

    arrow = plate.copy()
    arrow[45:50, 75:105] = (0.9, 0.1, 0.1)
    push = robot(6).copy()
    push[45:50, 80:110] = (0.9, 0.1, 0.1)
    good = go1_picture_checks([robot(0), robot(10)], [plate, plate], push, arrow, plate)
    assert not good["failures"], good
    assert good["robot_pixels"] == [15 * 40 + 2 * 20 * 3] * 2
    still = go1_picture_checks([robot(0), robot(0)], [plate, plate], push, arrow, plate)
    assert any("did not move" in f for f in still["failures"])
    empty = go1_picture_checks([plate, plate], [plate, plate], push, arrow, plate)
    assert any("too few robot pixels" in f for f in empty["failures"])
    white = np.ones((h, w, 3))
    blank = go1_picture_checks([white, white], [white, white], white, white, white)
    assert any("blank" in f for f in blank["failures"]) and len(blank["failures"]) >= 3
    no_arrow = go1_picture_checks([robot(0), robot(10)], [plate, plate], robot(6), plate, plate)
    assert any("red arrow" in f for f in no_arrow["failures"])
