"""``python -m prediflow.bench`` (issue #17): the JSON schema on a tiny configuration, FLOPs."""

from __future__ import annotations

import json

import pytest
import torch
import torch.nn.functional as F

from prediflow.bench import SCHEMA
from prediflow.bench.__main__ import configurations, main, parse_args
from prediflow.bench.latency import count_flops

LATENCY_KEYS = {"p50_ms", "p90_ms", "mean_ms", "min_ms", "max_ms"}


def test_json_schema_on_a_tiny_configuration(tmp_path) -> None:
    out = tmp_path / "bench.json"
    argv = ["--size", "tiny", "--nm", "2x3", "--dtype", "float32,bfloat16", "--threads", "1"]
    argv += ["--path", "shared,repeat", "--calls", "20", "--warmup", "1"]
    argv += ["--gemm-sizes", "32,64", "--gemm-repeats", "2", "--device", "cpu"]
    argv += ["--stream", "2x1", "--stream-frames", "6", "--json", str(out)]
    result = main(argv)
    stored = json.loads(out.read_text())
    assert stored == json.loads(json.dumps(result))
    assert stored["schema"] == SCHEMA
    mach = stored["machine"]
    for key in ("cpu", "cpu_flags", "logical_cores", "torch_threads", "load_avg", "torch"):
        assert key in mach
    assert len(mach["load_avg"]) == 3 and len(mach["load_avg_end"]) == 3
    assert {(g["dtype"], g["threads"]) for g in stored["gemm"]} == {
        ("float32", 1),
        ("bfloat16", 1),
    }
    for g in stored["gemm"]:
        assert [r["size"] for r in g["rates"]] == [32, 64]
        assert g["peak_gflops"] == max(r["gflops"] for r in g["rates"]) > 0
    assert len(stored["configs"]) == 4  # 2 dtypes x 2 paths
    for c in stored["configs"]:
        assert (c["size"], c["n"], c["m"], c["threads"], c["calls"]) == ("tiny", 2, 3, 1, 20)
        assert set(c["latency"]) == LATENCY_KEYS
        assert 0 < c["latency"]["p50_ms"] <= c["latency"]["p90_ms"] <= c["latency"]["max_ms"]
        assert c["flops"] > 0 and c["achieved_gflops"] > 0
        assert c["peak_ratio"] == pytest.approx(c["achieved_gflops"] / c["peak_gflops"])
        assert c["dtypes"]["refiner"] == c["dtype"] and c["params"]["refiner"] > 0
        assert isinstance(c["fits_60hz"], bool) and len(c["warmup_s"]) == 1
        assert set(c["parity"]) == {"max_abs_m", "mean_abs_m", "mean_over_spread"}
        if c["dtype"] == "float32":  # eager float32 against itself, same seed
            assert c["parity"]["max_abs_m"] == 0
        else:
            assert 0 < c["parity"]["mean_over_spread"] < 0.05
    shared = {c["dtype"]: c["flops"] for c in stored["configs"] if c["shared"]}
    repeat = {c["dtype"]: c["flops"] for c in stored["configs"] if not c["shared"]}
    assert shared["float32"] == shared["bfloat16"] < repeat["float32"]  # M-fold work saved
    s = stored["stream"]
    assert (s["n"], s["m"], s["frames"], s["fps"]) == (2, 1, 6, 60.0)
    assert set(s["latency"]) == LATENCY_KEYS and 0 <= s["over_budget"] <= 1
    assert len(s["histogram"]["counts"]) == len(s["histogram"]["edges_ms"])
    assert sum(s["histogram"]["counts"]) == 6


def test_configurations_are_the_product_of_the_options() -> None:
    args = parse_args(["--size", "tiny,cpu", "--nm", "50x10,10x1", "--compile", "off,on"])
    configs = configurations(args)
    assert len(configs) == 2 * 2 * 2 * 2  # sizes x NM x default dtypes x compile
    assert {(c.n, c.m) for c in configs} == {(50, 10), (10, 1)}
    with pytest.raises(SystemExit):
        parse_args(["--nm", "50"])
    with pytest.raises(SystemExit):
        parse_args(["--dtype", "float64"])


def test_flops_of_a_linear_and_of_cpu_attention() -> None:
    x, w = torch.randn(5, 7), torch.randn(3, 7)
    assert count_flops(lambda: F.linear(x, w)) == 2 * 5 * 7 * 3
    q = torch.randn(2, 4, 11, 8)
    # q k^T and (softmax) v: 2 * (2 B H T^2 d)
    assert count_flops(lambda: F.scaled_dot_product_attention(q, q, q)) == 4 * 2 * 4 * 11**2 * 8
