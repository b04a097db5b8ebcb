"""Remake the README's pictures in docs/img/.

    .venv/bin/pytest -q tests/test_browser_recordings.py   # the screenshots, into out/screenshots/
    .venv/bin/python docs/make_pictures.py

* ``docs/img/SCENARIO.png``: one browser screenshot per scenario (from ``out/screenshots/``, made by
  ``tests/test_browser_recordings.py``), shrunk to 320 x 240 and 64 colours;
* ``docs/img/pushbot_diagram_{lcp,drake}.svg``: ``GetGraphvizString(max_depth=1)`` of the pushbot-push
  Diagram on each plant, rendered by Graphviz's ``dot`` (skipped with a message when ``dot`` is absent);
* ``docs/img/pushbot_run.png``: the plot of ``cimpc run pushbot-push --duration 6 --plot``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
# scenario -> which of the test's two screenshots (t0, t1) shows it best
SCREENSHOTS = {"pushbot-push": 1, "hopper-in-place": 1, "hopper3d-forward": 1, "quadruped-forward": 0,
               "biped-walk": 1, "hopper-parkour": 1}


def shrink(src: Path, dst: Path, size=None, scale: float | None = None) -> None:
    """Resize ``src`` (to ``size`` or by ``scale``), reduce it to 64 colours and save it as ``dst``."""
    from PIL import Image

    im = Image.open(src).convert("RGB")
    if scale is not None:
        size = (int(im.width * scale), int(im.height * scale))
    im.resize(size, Image.LANCZOS).quantize(colors=64).save(dst, optimize=True)


def diagrams() -> None:
    """The pushbot-push Diagram's Graphviz pictures (LcpSimulator and MultibodyPlant)."""
    if shutil.which("dot") is None:
        print("dot not found (apt-get install graphviz): diagram SVGs not remade", file=sys.stderr)
        return
    from pydrake.geometry import Meshcat, MeshcatParams

    from cimpc_drake.diagrams import SCENARIOS

    for plant in ("lcp", "drake"):
        sc = SCENARIOS["pushbot-push"](plant=plant, meshcat=Meshcat(MeshcatParams(host="localhost", port=0)))
        sc.diagram.set_name(f"pushbot-push ({plant})")
        svg = subprocess.run(["dot", "-Tsvg"], input=sc.diagram.GetGraphvizString(max_depth=1).encode(),
                             capture_output=True, check=True).stdout
        (IMG / f"pushbot_diagram_{plant}.svg").write_bytes(svg)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--screenshots", type=Path, default=ROOT / "out" / "screenshots",
                    help="the browser test's screenshot folder")
    args = ap.parse_args(argv)
    IMG.mkdir(parents=True, exist_ok=True)
    for name, k in SCREENSHOTS.items():
        src = args.screenshots / f"{name}_t{k}.png"
        if src.is_file():
            shrink(src, IMG / f"{name}.png", size=(320, 240))
        else:
            print(f"{src} missing: run tests/test_browser_recordings.py first", file=sys.stderr)
    diagrams()
    with tempfile.TemporaryDirectory() as tmp:
        plot = Path(tmp) / "pushbot.png"
        from cimpc_drake.cli import main as cimpc

        code = cimpc(["run", "pushbot-push", "--duration", "6", "--plot", str(plot),
                      "--json", str(Path(tmp) / "pushbot.json")])
        if code == 0:
            shrink(plot, IMG / "pushbot_run.png", scale=0.75)
        else:
            print("pushbot-push did not succeed: plot not remade", file=sys.stderr)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    raise SystemExit(main())
