"""Peer comparison, run by hand (not in CI): Stable-Baselines3's TD3 or SAC on the Gymnasium
wrapper of the paper's MDP (proposed scheme, the shipped default scenario), evaluated on the
seeds `sixdma eval` and `sixdma baseline --seed 1000000` use.

    pip install stable-baselines3 torch gymnasium pettingzoo numpy maturin
    maturin develop --release -m python/Cargo.toml
    nice -n 10 python python/peer/sb3_peer.py --algo td3 --steps 60000 --seed 0
    nice -n 10 python python/peer/sb3_peer.py --algo sac --steps 60000 --seed 0

Everything is SB3's default except what the MDP needs: Gaussian exploration noise with
sigma = 0.1 on every action (TD3; SAC explores with its own entropy term) and
learning_starts = 1000. One step is one slot; an episode is K = 60 slots, so 60 000 steps are
the 1000 episodes of `sixdma train`. The reward is `gym_env`'s default, "sum": the sum of the
six agents' core rewards of the slot.

Evaluation: 20 episodes, deterministic actions, seeds 1 000 000 ... 1 000 019 (`reset(seed=s)`).
It prints the mean per-slot sum rate (bit/s/Hz, the core's `EpisodeMetrics`), the share of
slots meeting Gamma_min, the violations, and the fraction of the optimiser baseline's sum rate
on the same seeds (`sixdma baseline --policy optimizer --episodes 20 --seed 1000000`: 1.7948).
"""

import argparse
import json
import random
import sys
import time

import numpy as np
import torch
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise

import sixdma

EVAL_SEED = 1_000_000
OPTIMIZER_SUM_RATE = 1.7948  # sixdma baseline --policy optimizer --episodes 20 --seed 1000000
SLOTS = 60


class Progress(BaseCallback):
    """Prints the training episodes' mean sum rate; stops at the wall-time limit."""

    def __init__(self, every_episodes, time_limit_s):
        super().__init__()
        self.every = every_episodes
        self.time_limit_s = time_limit_s
        self.start = None
        self.rates = []
        self.returns = []
        self.ret = 0.0
        self.slot_rates = []
        self.stopped_early = False

    def _on_training_start(self):
        self.start = time.time()

    def _on_step(self):
        # SB3's Monitor overwrites info["episode"] at the end of an episode, so the per-slot
        # sum rates are averaged here.
        info = self.locals["infos"][0]
        self.ret += float(self.locals["rewards"][0])
        self.slot_rates.append(info["sum_rate_bps_hz"])
        if self.locals["dones"][0]:
            self.rates.append(float(np.mean(self.slot_rates)))
            self.returns.append(self.ret)
            self.ret = 0.0
            self.slot_rates = []
            if len(self.rates) % self.every == 0:
                el = time.time() - self.start
                print(
                    f"episode {len(self.rates):5d}  steps {self.num_timesteps:6d}  "
                    f"sum rate (last {self.every}) {np.mean(self.rates[-self.every:]):.4f}  "
                    f"return {np.mean(self.returns[-self.every:]):9.2f}  "
                    f"{self.num_timesteps / el:6.1f} steps/s  {el:7.1f} s",
                    flush=True,
                )
        if self.time_limit_s and time.time() - self.start > self.time_limit_s:
            self.stopped_early = True
            return False
        return True


def evaluate(model, episodes, scenario, scheme):
    env = sixdma.gym_env(scenario=scenario, scheme=scheme, seed=EVAL_SEED)
    per_episode = []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        m = info["episode"]
        per_episode.append(
            {
                "seed": EVAL_SEED + i,
                "mean_sum_rate_bps_hz": m["mean_sum_rate_bps_hz"],
                "slots": m["slots"],
                "sensing_shortfall_slots": m["sensing_shortfall_slots"],
                "mean_sensing_snr": m["mean_sensing_snr"],
                "violations": m["violations"],
                "hard_violations": m["hard_violations"],
                "shield_interventions": m["shield_interventions"],
                "trace_hash": str(info["trace_hash"]),
            }
        )
    slots = sum(e["slots"] for e in per_episode)
    rate = float(np.mean([e["mean_sum_rate_bps_hz"] for e in per_episode]))
    viol = {}
    for e in per_episode:
        for k, v in e["violations"].items():
            viol[k] = viol.get(k, 0) + v
    return {
        "episodes": episodes,
        "mean_sum_rate_bps_hz": rate,
        "fraction_of_optimizer": rate / OPTIMIZER_SUM_RATE,
        "gamma_min_met_share": 1.0 - sum(e["sensing_shortfall_slots"] for e in per_episode) / slots,
        "mean_sensing_snr_db": float(10 * np.log10(np.mean([e["mean_sensing_snr"] for e in per_episode]))),
        "violations": viol,
        "hard_violations": sum(e["hard_violations"] for e in per_episode),
        "shield_interventions": sum(e["shield_interventions"] for e in per_episode),
        "per_episode": per_episode,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=["td3", "sac"], default="td3")
    p.add_argument("--steps", type=int, default=60 * 1000, help="environment steps (slots); 60 per episode")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scheme", default="proposed")
    p.add_argument("--scenario", default=None, help="None: the shipped scenarios/default.toml")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--time-limit", type=float, default=0, help="stop training after this many seconds (0: none)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--every", type=int, default=50, help="print progress every this many episodes")
    p.add_argument("--json", default=None, help="write the result here")
    a = p.parse_args()

    torch.set_num_threads(a.threads)
    random.seed(a.seed)
    np.random.seed(a.seed)
    torch.manual_seed(a.seed)

    env = sixdma.gym_env(scenario=a.scenario, scheme=a.scheme, seed=a.seed)
    n = env.action_space.shape[0]
    if a.algo == "td3":
        noise = NormalActionNoise(np.zeros(n), 0.1 * np.ones(n))
        model = TD3("MlpPolicy", env, action_noise=noise, learning_starts=1000, seed=a.seed, device="cpu", verbose=0)
    else:
        model = SAC("MlpPolicy", env, learning_starts=1000, seed=a.seed, device="cpu", verbose=0)

    cb = Progress(a.every, a.time_limit)
    t0 = time.time()
    model.learn(total_timesteps=a.steps, callback=cb)
    train_s = time.time() - t0
    steps = model.num_timesteps
    print(
        f"trained {a.algo} for {steps} steps ({steps / SLOTS:.0f} episodes) in {train_s:.0f} s"
        + (" (stopped at the time limit)" if cb.stopped_early else ""),
        flush=True,
    )

    t1 = time.time()
    ev = evaluate(model, a.eval_episodes, a.scenario, a.scheme)
    eval_s = time.time() - t1
    nz = {k: v for k, v in ev["violations"].items() if v}
    print(
        f"eval ({a.eval_episodes} episodes, seeds {EVAL_SEED}...{EVAL_SEED + a.eval_episodes - 1}, deterministic):\n"
        f"  mean per-slot sum rate  {ev['mean_sum_rate_bps_hz']:.4f} bit/s/Hz\n"
        f"  fraction of optimiser   {ev['fraction_of_optimizer']:.4f}  (optimiser {OPTIMIZER_SUM_RATE})\n"
        f"  Gamma_min met           {100 * ev['gamma_min_met_share']:.1f} % of slots "
        f"(mean sensing SNR {ev['mean_sensing_snr_db']:+.2f} dB)\n"
        f"  violations              {nz or 0}; hard {ev['hard_violations']}; "
        f"shield interventions {ev['shield_interventions']}",
        flush=True,
    )
    if a.json:
        out = {
            "algo": a.algo,
            "seed": a.seed,
            "scheme": a.scheme,
            "scenario": a.scenario,
            "steps_requested": a.steps,
            "steps": int(steps),
            "stopped_early": cb.stopped_early,
            "train_wall_s": train_s,
            "eval_wall_s": eval_s,
            "train_episode_sum_rates": cb.rates,
            "versions": {
                "python": sys.version.split()[0],
                "torch": torch.__version__,
                "stable_baselines3": __import__("stable_baselines3").__version__,
            },
            "eval": ev,
        }
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
