"""benchmarks/gpu_check.py: its comparison helpers, and the CPU smoke run of all three sections (our kernels
vs fla's naive recurrence per episode segment and a float64 reference, a tiny WSLA bf16 training step, tiny
random-weight SigLIP towers). The GPU run itself has not happened in this project (see the README)."""

import json
import math

import pytest
import torch

from tests.bench.loader import load_benchmark



@pytest.fixture(scope="module")
def gc():
    return load_benchmark("gpu_check")


def test_rel_err_compare_and_tolerances(gc):
    ref = torch.tensor([3.0, 4.0])
    assert gc.rel_err(ref, ref) == 0.0
    assert math.isclose(gc.rel_err(torch.tensor([3.0, 4.5]), ref), 0.1)
    assert gc.rel_err(torch.tensor([float("nan"), 4.0]), ref) == math.inf
    assert gc.rel_err(torch.zeros(2), torch.zeros(2)) == 0.0
    with pytest.raises(ValueError, match="shapes differ"):
        gc.rel_err(torch.zeros(3), ref)
    refs = {"o": ref, "S": ref, "dq": ref}
    assert gc.compare({"o": ref, "S": ref * 1.01}, refs) == {"o": 0.0, "S": pytest.approx(0.01)}
    with pytest.raises(ValueError, match=r"cannot compare \['S'\]"):
        gc.compare({"o": ref}, refs)
    tol = gc.TOLERANCES["float32"]
    assert gc.within({"o": tol, "S": 0.0}, "float32")
    assert not gc.within({"o": tol * 1.01}, "float32")
    assert not gc.within({"o": math.inf}, "bfloat16")
    assert not gc.within({}, "float32")
    with pytest.raises(ValueError, match="no tolerance for dtype 'float16'"):
        gc.within({"o": 0.0}, "float16")


def test_segments(gc):
    es = torch.tensor([False, False, True, False, True])
    assert gc.segments(es) == [(0, 2), (2, 4), (4, 5)]
    assert gc.segments(torch.tensor([True, False])) == [(0, 2)]
    assert gc.segments(torch.zeros(3, dtype=torch.bool)) == [(0, 3)]


def test_kernel_check_catches_a_wrong_kernel(gc):
    """A form that ignores episode starts fails its tolerance (the check can fail)."""
    s = gc.QUICK
    x = gc.kernel_inputs(s, torch.float32, "cpu", gated=True)
    assert x["episode_start"][:, 1:].any()
    ref = gc.run_form(gc._lanav("fused_recurrent_gated_delta_rule", True), x, torch.float64)
    no_starts = gc._lanav("chunk_gated_delta_rule", True)
    wrong = gc.run_form(lambda q, k, v, g, b, h0, es: no_starts(q, k, v, g, b, h0, None), x)
    assert not gc.within(gc.compare(wrong, ref), "float32")
    right = gc.run_form(gc.fla_naive_segments, x)
    assert gc.within(gc.compare(right, ref), "float32")


def test_cpu_quick_smoke_run_writes_its_report(gc, tmp_path, capsys):
    path = tmp_path / "gc.json"
    assert gc.main(["--device", "cpu", "--quick", "--json", str(path)]) == 0
    rep = json.loads(path.read_text())
    assert rep["pass"] is True and rep["device"] == "cpu" and set(rep["sections"]) == {"kernels", "train", "siglip"}
    rows = rep["sections"]["kernels"]["rows"]
    checked = [r for r in rows if "pass" in r]
    assert len(checked) == 2 * 2 * 4 and all(r["pass"] and r["max_err"] <= r["tol"] for r in checked)
    assert {r["form"] for r in checked} == {"lanav chunk (torch)", "lanav recurrent (torch)",
                                            "lanav cpu-fused (numba)", "fla naive recurrent (segments)"}
    for r in checked:   # every gradient was compared (the delta rule has no g)
        assert {k for k in r if k.startswith("err_d")} == {f"err_d{n}" for n in gc.GRAD_NAMES
                                                           if n != "g" or r["kernel"] == "gated_delta_rule"}
    train = rep["sections"]["train"]["rows"][0]
    assert train["steps_per_s"] > 0 and math.isfinite(train["loss"])
    sig = rep["sections"]["siglip"]["rows"]
    assert [r["out_dim"] for r in sig] == [64, 64] and all(r["pass"] for r in sig)
    assert "PASS" in capsys.readouterr().out


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message given where there is no CUDA")
def test_without_cuda_it_says_so(gc, capsys):
    assert gc.main([]) == 2
    assert "no CUDA device" in capsys.readouterr().err
