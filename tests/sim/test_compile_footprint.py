"""What a cold numba cache compiles: each kernel once, no second copy for another argument type.

A fresh clone (or a new ``lanav.sim`` source hash) compiles every kernel at first use, inside the main job's
time. Three things doubled that work and are kept out: the renderer's per-env function compiled for the
parallel loop's index as int64 and as uint64, the teacher's escape search calling ``_step_one`` with constant
(literal-typed) arguments, and array-to-slice assignments in the kernels, each of which compiles numba's
shape-mismatch error path (string formatting, seconds a kernel). The slow test compiles the renderer and the
escape search in a fresh interpreter with an empty cache folder (~20 s) and checks their signatures (the slice
assignments' error path is not visible to a cheap check: benchmarks/bench_cold_start.py measures the whole); the
fast one checks ``_grow``'s rewritten copy.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from lanav.sim.geodesic import _grow


def test_grow_keeps_the_buckets_and_doubles_the_columns():
    b = np.arange(12, dtype=np.int64).reshape(3, 4)
    g = _grow(b)
    assert g.shape == (3, 8) and g.dtype == np.int64
    np.testing.assert_array_equal(g[:, :4], b)


_PROBE = textwrap.dedent("""
    import json, math
    import numpy as np
    from lanav.sim import render, agent
    from lanav.sim.agent import AgentState
    from lanav.sim.experts import _escape_kernel
    from lanav.sim.render import Renderer
    from lanav.sim.types import SimConfig
    from tests.fakes.homes import random_home

    home = random_home(1)
    Renderer(SimConfig(width=16, height=12)).render([home] * 3, [AgentState(2.0, 2.0, 0.3, 0.0)] * 3)
    nav = home.navigable
    _escape_kernel(nav.astype(np.uint8).ravel(), nav, home.cells, home.object_index, np.zeros(nav.shape),
                   np.zeros((1, 2)), float(home.cell_size), 2.0, 2.0, 0.3, 0.0, math.radians(30), 6, 0.25,
                   math.radians(30), math.radians(30), True, 1.0)
    print(json.dumps({"render_env": [str(s) for s in render._render_env.signatures],
                      "step_one": [str(s) for s in agent._step_one.signatures]}))
""")


@pytest.mark.slow
def test_a_cold_cache_compiles_each_kernel_once(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True, cwd=root)
    sigs = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(sigs["render_env"]) == 1 and sigs["render_env"][0].startswith("(int64,"), sigs["render_env"]
    assert sigs["step_one"] and not any("Literal" in s for s in sigs["step_one"]), sigs["step_one"]
