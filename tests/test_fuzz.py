"""Seeded fuzz of hostile scenario files (issue 16): no code runs, no crash, no hang.

The inputs and the harness are in ``tests/fuzz_inputs.py``. The harness runs in a child
interpreter (``python tests/fuzz_inputs.py --json ...``) so that the mobman and numba
caches, the canary files and every input live in pytest's ``tmp_path``, whatever this
process imported before. The default run takes every code-execution input (the two compiled
runs with one hostile name each through the one that holds both) and a seeded sample of the
other families (``subset(..., "fast")``); ``-m slow`` runs all of them.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import fuzz_inputs as fz

HERE = Path(__file__).resolve().parent


def test_generator_is_deterministic_and_covers_every_family():
    a = fz.generate()
    b = fz.generate()
    assert fz.digest(a) == fz.digest(b)
    assert fz.digest(fz.generate(fz.SEED + 1)) != fz.digest(a)
    assert len(a) >= 1200
    assert len({x.id for x in a}) == len(a)
    counts = collections.Counter(x.family for x in a)
    assert set(counts) == set(fz.FAMILIES)
    assert counts["cli"] == 30
    assert {x.expect for x in a} == {"error", "run", "either"}
    # the payloads write their canary; the compiled path and robot names are covered
    code = [x for x in a if x.family == "code_exec"]
    assert sum(any(fz.CANARY.encode() in c for _, c in x.files) for x in code) >= 100
    assert any(x.fast for x in code) and any(x.fresh_cache for x in code)
    small = fz.subset(a, "fast")
    assert [x.id for x in small] == [x.id for x in fz.subset(b, "fast")]
    assert {x.id for x in code if not x.heavy} <= {x.id for x in small}
    # the heavy ones (a model and a loop compiled each) are the compiled runs with one hostile
    # name; the default's compiled run puts each of their names where they put it
    heavy = [x for x in code if x.heavy]
    both = [x for x in small if x.family == "code_exec" and x.fast and x.fresh_cache]
    assert len(heavy) == 2 and all(x.fast and x.fresh_cache for x in heavy) and len(both) == 1

    def spec(x):
        return tomllib.loads(dict(x.files)[fz.MAIN].decode())["robot"]["spec"]

    for h in heavy:
        hs, bs, pos = spec(h), spec(both[0]), h.field.removeprefix("robot.spec.")
        assert pos in ("name", "links[0].name")
        assert (hs["name"] if pos == "name" else hs["links"][0]["name"]) == \
            (bs["name"] if pos == "name" else bs["links"][0]["name"])
        assert fz.CANARY.encode() in dict(h.files)[fz.MAIN]
    assert set(x.family for x in small) == set(fz.FAMILIES)


def test_classify_rules():
    inp = fz.FuzzInput(id="t-0001", family="values", field="controller.K1", desc="", expect="error", files=())
    assert fz.classify(inp, {"kind": "ran", "status": "success"}, True) == ("code_executed", "the canary file exists")
    assert fz.classify(inp, {"kind": "timeout"}, False)[0] == "hang"
    assert fz.classify(inp, {"kind": "raised", "exc_type": "TypeError"}, False)[0] == "crash"
    assert fz.classify(inp, {"kind": "ran", "status": "diverged"}, False)[0] == "accepted_bad"
    assert fz.classify(inp, {"kind": "refused", "message": "controller.K1: expected a number"}, False)[0] == "clean"
    assert fz.classify(inp, {"kind": "refused", "message": "controller.K11: expected"}, False)[0] == "unclear"
    assert fz.classify(inp, {"kind": "refused", "message": "K1: bad\nsecond line"}, False)[0] == "unclear"
    assert fz.classify(inp, {"kind": "cli", "exit": 1, "stderr": "mobman: error: K1"}, False)[0] == "crash"
    assert fz.classify(inp, {"kind": "cli", "exit": 2, "stderr": "mobman: error: K1 bad\n"}, False)[0] == "clean"
    assert fz.classify(inp, {"kind": "cli", "exit": 2, "stderr": "a\nmobman: error: K1\n"}, False)[0] == "unclear"
    assert fz.classify(inp, {"kind": "cli", "exit": 3, "stderr": ""}, False)[0] == "accepted_bad"
    ok = fz.FuzzInput(id="t-0002", family="values", field="initial.q[2]", desc="", expect="run", files=())
    assert ok.tokens == ("q",)
    assert fz.classify(ok, {"kind": "ran", "status": "failed"}, False)[0] == "clean"
    assert fz.classify(ok, {"kind": "refused", "message": "initial.q: no"}, False)[0] == "refused_valid"
    warn = "WARNING mobman.sim.simulate: simulation stopped: diverged\n"
    assert fz.classify(ok, {"kind": "cli", "exit": 3, "stderr": warn}, False)[0] == "clean"


def _run_fuzz(tmp_path: Path, subset: str, timeout: float) -> tuple[list[fz.Outcome], dict]:
    import mobman

    src = Path(mobman.__file__).resolve().parents[1]
    work = tmp_path / "fuzz"
    env = {**os.environ, "MOBMAN_CACHE": str(work / "cache"), "NUMBA_CACHE_DIR": str(work / "numba"),
           "PYTHONPATH": os.pathsep.join(p for p in (str(src), os.environ.get("PYTHONPATH", "")) if p)}
    out = tmp_path / "fuzz.json"
    cmd = [sys.executable, str(HERE / "fuzz_inputs.py"), "--subset", subset, "--workdir", str(work),
           "--json", str(out), "--quiet"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-4000:]
    data = json.loads(out.read_text())
    assert Path(data["meta"]["mobman"]).resolve().parents[1] == src
    return [fz.Outcome(**o) for o in data["outcomes"]], data["meta"]


def _assert_clean(outcomes: list[fz.Outcome]) -> None:
    counts = collections.Counter(o.outcome for o in outcomes)
    bad = [o for o in outcomes if o.outcome != "clean"]
    if bad:
        pytest.fail(f"{len(bad)} of {len(outcomes)} fuzz inputs are not clean "
                    f"({', '.join(f'{k} {counts[k]}' for k in fz.OUTCOMES if counts[k])}):\n"
                    + fz.offenders_table(bad), pytrace=False)


def test_fuzz_default_subset(tmp_path):
    outcomes, _ = _run_fuzz(tmp_path, "fast", timeout=900)
    assert len(outcomes) == len(fz.subset(fz.generate(), "fast"))
    _assert_clean(outcomes)


@pytest.mark.slow
def test_fuzz_all(tmp_path):
    outcomes, _ = _run_fuzz(tmp_path, "all", timeout=7200)
    assert len(outcomes) >= 1200
    _assert_clean(outcomes)
