"""The core's actor forward (cargo bench) beside a PyTorch single-sample forward of the same
actor shapes, on the same CPU, in one run (issue 14 §3). Not used by CI or any test.

    python core/benches/torch_compare.py            # needs torch (any venv that has it)

Runs `cargo bench -p sixdma-core --bench core -- actor_f32` (divan, median per forward),
then times `torch.nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh)` of each shape on
one sample (float32, eval, `torch.inference_mode()`, one intra-op thread), median of 2 000
calls after a warm-up, and prints both and their ratio.
"""

import re
import subprocess
import sys
import time

import torch

SHAPES = {"uav_actor_f32": (10, 4), "beam_actor_f32": (56, 32), "sixdma_actor_f32": (15, 6)}
UNIT = {"ns": 1e-3, "µs": 1.0, "us": 1.0, "ms": 1e3}


def cargo_medians():
    out = subprocess.run(
        ["cargo", "bench", "-j", "2", "-p", "sixdma-core", "--bench", "core", "--", "actor_f32"],
        check=True, capture_output=True, text=True,
    ).stdout
    medians = {}
    for line in out.splitlines():
        m = re.search(r"(\w+_actor_f32)\s.*?│.*?│\s*([\d.]+)\s*(ns|µs|us|ms)\s*│", line)
        if m:
            medians[m.group(1)] = float(m.group(2)) * UNIT[m.group(3)]
    return medians


def torch_median_us(inputs, outputs, calls=2000):
    net = torch.nn.Sequential(
        torch.nn.Linear(inputs, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(),
        torch.nn.Linear(64, outputs), torch.nn.Tanh(),
    ).eval()
    x = torch.randn(1, inputs)
    times = []
    with torch.inference_mode():
        for _ in range(200):
            net(x)
        for _ in range(calls):
            t0 = time.perf_counter_ns()
            net(x)
            times.append(time.perf_counter_ns() - t0)
    times.sort()
    return times[len(times) // 2] / 1e3


def main():
    torch.set_num_threads(1)
    core = cargo_medians()
    print(f"torch {torch.__version__}, 1 thread; core: cargo bench median")
    print(f"{'actor':<18}{'core µs':>10}{'torch µs':>10}{'torch/core':>12}")
    for name, (i, o) in SHAPES.items():
        if name not in core:
            sys.exit(f"no cargo bench median for {name}")
        t = torch_median_us(i, o)
        print(f"{name:<18}{core[name]:>10.3f}{t:>10.2f}{t / core[name]:>11.1f}x")


if __name__ == "__main__":
    main()
