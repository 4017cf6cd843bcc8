"""benchmarks/peer_holistic.py (issue 24 item 3) without its peer: the peer itself runs in a
separate venv with the Robotics Toolbox, so only the driver's refusals are tested here, and
the reference it shares with mobman's rows."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "peer_holistic.py"
sys.path.insert(0, str(SCRIPT.parent))
import peer_holistic as ph


def _run(*args: str, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path / "out"), *args],
                          capture_output=True, text=True, timeout=60, check=False)


def test_missing_peer_python_is_one_line_and_exit_2(tmp_path):
    proc = _run("--peer-python", "/nonexistent", tmp_path=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "/nonexistent" in lines[0], proc.stderr
    assert proc.stdout == ""
    assert not (tmp_path / "out").exists()


def test_bad_rate_is_one_line_and_exit_2(tmp_path):
    proc = _run("--peer-python", "/nonexistent", "--rates", "0", tmp_path=tmp_path)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_reference_is_the_circle_and_its_velocity():
    t = np.linspace(0.0, 20.0, 401)
    p, v = ph.reference(t)
    assert np.allclose(np.linalg.norm(p[:, :2] - [0.6, 1.0], axis=1), 1.0)
    assert np.allclose(p[:, 2], 0.8)
    assert np.allclose(p[0], [0.6, 0.0, 0.8]) and np.allclose(p[-1], p[0])
    assert np.allclose(np.gradient(p, t, axis=0)[1:-1], v[1:-1], atol=1e-3)
    assert np.allclose(np.linalg.norm(v, axis=1), math.pi / 10)
