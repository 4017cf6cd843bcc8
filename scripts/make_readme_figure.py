"""Write docs/img/case1-tour.png, the README's quick-tour figure: case 1's last animation frame.

    PYTHONPATH=src python3 scripts/make_readme_figure.py [RUN_DIR]

RUN_DIR defaults to out/case1 (made with `mobman run case1 --out out/case1`).
"""

import sys
from pathlib import Path

from PIL import Image

from mobman.sim import SimResult
from mobman.viz.animate import render_frames

run = Path(sys.argv[1] if len(sys.argv) > 1 else "out/case1")
result = SimResult.load(run)
frame = next(render_frames(result, [len(result.t) - 1], dpi=72))
out = Path(__file__).resolve().parents[1] / "docs" / "img" / "case1-tour.png"
Image.fromarray(frame).save(out, optimize=True)
print(f"wrote {out} ({out.stat().st_size // 1024} KiB)")
