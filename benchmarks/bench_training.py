"""Training throughput of fast-ppo beside SB3's PPO paths, as ratios measured in one run.

    python -m benchmarks.bench_training [--repeats 3] [--env MCAWaypoint-v0] [--json FILE]

Each figure is the median of ``--repeats`` runs of env steps per second of training (rollouts and
updates, everything a run does but evaluation and checkpoints):

- ``fast-ppo`` (:mod:`baselines.rl.fast_ppo`, its shipped hyperparameters): the marginal rate
  over ``--fast-updates`` updates after a first one (start-up, the first layouts and torch's
  warm-up excluded), with the shares of the time in the env, in the rollout's forward passes
  and in the updates;
- SB3 PPO with the large-batch preset on the native VecEnv adapter (256 envs, ``n_steps=32
  batch_size=4096 n_epochs=4``, 2 torch threads);
- SB3 PPO ``--vec native`` with the shipped ``ppo.yml`` (8 envs, one torch thread): the
  baseline of the ratios;
- the same with 8 pymunk envs (DummyVecEnv), SB3's usual path.

Timings of the SB3 paths come from :func:`baselines.rl.bench_throughput.measure` (start-up
included, as SB3 counts). The machines are shared and noisy: compare ratios of one run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any


def fast_ppo_rate(env_id: str, updates: int, threads: int) -> dict[str, float]:
    """Marginal env steps/s of fast-ppo over ``updates`` updates after a first, and the time shares."""
    import torch

    from baselines.rl.fast_ppo import FastPPO, load_config

    torch.set_num_threads(threads)
    trainer = FastPPO(env_id, load_config(env_id), seed=0)
    total = (updates + 1) * trainer.config.batch_size
    trainer.collect()
    trainer.update(1.0)
    trainer.timing = {k: 0.0 for k in trainer.timing}
    start, t0 = trainer.state.global_step, time.perf_counter()
    while trainer.state.global_step < total:
        trainer.collect()
        trainer.update(1.0 - trainer.state.global_step / total)
    elapsed = time.perf_counter() - t0
    busy = sum(trainer.timing.values())
    return {"steps_per_s": (trainer.state.global_step - start) / elapsed,
            **{f"{k[:-2]}_share": v / busy for k, v in trainer.timing.items()}}


SB3_SETUPS = (
    ("SB3 PPO, large-batch preset, native, 256 envs", 256, "native", ["n_steps=32", "batch_size=4096", "n_epochs=4"], 2, 16),
    ("SB3 PPO --vec native, shipped ppo.yml, 8 envs", 8, "native", [], 1, 4),
    ("SB3 PPO, 8 pymunk envs (DummyVecEnv), shipped ppo.yml", 8, "dummy", [], 1, 2),
)
"""(label, n_envs, vectorization, overrides, torch threads, rollouts per run)."""
BASELINE = SB3_SETUPS[1][0]


def measure_all(env_id: str, repeats: int, fast_updates: int, scale: float = 1.0) -> list[dict[str, Any]]:
    """One row per trainer: label, median steps/s, ratio to the baseline, time shares."""
    from baselines.rl.bench_throughput import measure

    if repeats < 3:
        raise ValueError(f"repeats must be at least 3 (medians of several runs), got {repeats!r}")
    rows = []
    fast = [fast_ppo_rate(env_id, fast_updates, threads=2) for _ in range(repeats)]
    rows.append({"label": "fast-ppo, 1,024 envs x 32 steps (marginal rate)",
                 **{k: statistics.median(r[k] for r in fast) for k in fast[0]}})
    for label, n_envs, vec, overrides, threads, rollouts in SB3_SETUPS:
        n_steps = 32 if overrides else 512
        timesteps = max(1, int(rollouts * scale)) * n_envs * n_steps
        runs = [measure("ppo", env_id, n_envs, timesteps, vec, overrides, threads=threads) for _ in range(repeats)]
        rows.append({"label": label, "steps_per_s": statistics.median(r["steps_per_s"] for r in runs),
                     "env_share": statistics.median(r["env_s"] / r["total_s"] for r in runs),
                     "update_share": statistics.median(r["train_s"] / r["total_s"] for r in runs)})
    base = next(r["steps_per_s"] for r in rows if r["label"] == BASELINE)
    for r in rows:
        r["ratio"] = r["steps_per_s"] / base
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_training", description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="MCAWaypoint-v0")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fast-updates", type=int, default=6, help="fast-ppo updates timed per run (after one not timed)")
    parser.add_argument("--scale", type=float, default=1.0, help="multiplies the SB3 runs' length")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    try:
        rows = measure_all(args.env, args.repeats, args.fast_updates, args.scale)
    except ValueError as exc:
        parser.error(str(exc))
    print(f"{'trainer':58s} {'steps/s':>9s} {'ratio':>8s}  shares (env / forward / update)")
    for r in rows:
        shares = " / ".join("-" if r.get(k) is None else f"{r[k]:.0%}" for k in ("env_share", "forward_share", "update_share"))
        print(f"{r['label']:58s} {r['steps_per_s']:9,.0f} {r['ratio']:7.1f}x  {shares}")
    print(f"ratios to: {BASELINE}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
