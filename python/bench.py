"""Slot-steps per second through the Gymnasium wrapper with random actions (issue 15 §8).

    python python/bench.py [--seconds 3] [--num-envs 64]

Prints one line per path: the Gymnasium wrapper (`sixdma.gym_env`) with uniform random
actions drawn up front in blocks and with `action_space.sample()` per step, the batched vector
env (`sixdma.vector_env`, one Rust call per batch of slots), and the PettingZoo env.
Episodes are reset as they end, inside the timed loop. Each line gives slot-steps per second
of wall time and per second of this process's CPU time (the same on an idle machine; on a
shared one the second is what a free core would give).
"""

import argparse
import time

import numpy as np

import sixdma


def timed(seconds, body):
    """(steps per wall second, steps per CPU second of this process): on a shared machine
    the second is what an idle core would give."""
    steps, t0, c0 = 0, time.perf_counter(), time.process_time()
    while True:
        steps += body()
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return steps / dt, steps / max(time.process_time() - c0, 1e-9)


def gym_block(seconds, block=4096):
    env = sixdma.gym_env(seed=0)
    env.reset()
    rng = np.random.default_rng(0)

    def body():
        actions = rng.uniform(-1.0, 1.0, (block, 54)).astype(np.float32)
        for a in actions:
            _, _, done, _, _ = env.step(a)
            if done:
                env.reset()
        return block

    return timed(seconds, body)


def gym_sample(seconds, block=1024):
    env = sixdma.gym_env(seed=0)
    env.reset()
    env.action_space.seed(0)

    def body():
        for _ in range(block):
            _, _, done, _, _ = env.step(env.action_space.sample())
            if done:
                env.reset()
        return block

    return timed(seconds, body)


def vector(seconds, n):
    env = sixdma.vector_env(num_envs=n, seed=0)
    env.reset()
    rng = np.random.default_rng(0)

    def body():
        env.step(rng.uniform(-1.0, 1.0, (n, 54)).astype(np.float32))
        return n

    return timed(seconds, body)


def parallel(seconds, block=1024):
    env = sixdma.parallel_env(seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    layout = [(name, at, at + w) for name, at, w in sixdma._core.ACTION_LAYOUT]

    def body():
        flat = rng.uniform(-1.0, 1.0, (block, 54)).astype(np.float32)
        for a in flat:
            env.step({name: a[i:j] for name, i, j in layout})
            if not env.agents:
                env.reset()
        return block

    return timed(seconds, body)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    p.add_argument("--num-envs", type=int, default=64, help="vector env width")
    args = p.parse_args()
    rows = [
        ("gym_env, random actions drawn in blocks", gym_block(args.seconds)),
        ("gym_env, action_space.sample() per step", gym_sample(args.seconds)),
        (f"vector_env(num_envs={args.num_envs}), random actions", vector(args.seconds, args.num_envs)),
        ("parallel_env (PettingZoo), random actions", parallel(args.seconds)),
    ]
    print(f"{'wall':>12} {'per CPU-s':>12}  slot-steps/s")
    for name, (wall, cpu) in rows:
        print(f"{wall:12,.0f} {cpu:12,.0f}  {name}")


if __name__ == "__main__":
    main()
