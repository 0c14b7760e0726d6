"""Cost per call of the RL features extractors, and the look-ahead's numpy against its compiled form.

    python -m benchmarks.bench_lookahead [--repeats 25] [--batches 1 8 256]

Observations come from MCAWaypoint-v0 (flat) episodes on the first validation layouts, driven by
a fixed noisy cruise. For each batch size (1: an evaluation step; 8: a rollout step of the shipped
runs; 256: a training minibatch), printed: the median time of one forward pass, in ms, of
``navigation_geometry``, and of ``navigation_lookahead`` with the numpy and the numba look-ahead
(:func:`baselines.rl.features.set_lookahead_backend`), each timed in turn within every repeat so
that the ratios compare like with like on a shared machine; and whether the two forms gave the same
features. One torch thread, as in training. Needs numba for the compiled column.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
import torch

import mca_gym  # noqa: F401  (registers the envs)
from baselines.rl.features import NavigationGeometryExtractor, NavigationLookaheadExtractor, set_lookahead_backend
from mca_gym.scenarios.generator import suite_seeds


def observations(n: int, seed: int = 0) -> torch.Tensor:
    """``n`` flat observations of cruising episodes on the first validation layouts."""
    env = gym.make("MCAWaypoint-v0", observation_format="flat")
    rng, seen = np.random.default_rng(seed), []
    for layout in suite_seeds("validation"):
        obs, _ = env.reset(seed=int(layout), options={"layout_seed": int(layout)})
        done = False
        while not done and len(seen) < n:
            seen.append(obs)
            obs, _, terminated, truncated, _ = env.step(np.array([0.6, 0.0]) + rng.uniform(-0.4, 0.4, 2))
            done = terminated or truncated
        if len(seen) >= n:
            break
    env.close()
    return torch.as_tensor(np.array(seen))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=25)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 8, 256])
    args = ap.parse_args(argv)
    if args.repeats < 1 or min(args.batches) < 1:
        ap.error("--repeats and --batches must be >= 1")
    torch.set_num_threads(1)
    obs = observations(max(args.batches))
    space = gym.make("MCAWaypoint-v0", observation_format="flat").observation_space
    # eval mode, as in rollouts and evaluation: every call computes its features (training mode would keep them)
    geometry, lookahead = NavigationGeometryExtractor(space).eval(), NavigationLookaheadExtractor(space).eval()
    try:
        set_lookahead_backend("numba")
        lookahead(obs[:1])  # compile (or load numba's cache) outside the timing
        forms = ("numpy", "numba")
    except ValueError as exc:
        print(f"numba look-ahead skipped: {exc}")
        forms = ("numpy",)
    print(f"median ms per forward pass over {args.repeats} repeats (one torch thread)")
    print(f"{'batch':>6} {'geometry':>9} " + " ".join(f"{'lookahead/' + f:>16}" for f in forms) + "  same features")
    with torch.no_grad():
        for batch in args.batches:
            x = obs[:batch]
            times: dict[str, list[float]] = {name: [] for name in ("geometry", *forms)}
            out = {}
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                geometry(x)
                times["geometry"].append(time.perf_counter() - t0)
                for form in forms:
                    set_lookahead_backend(form)
                    t0 = time.perf_counter()
                    out[form] = lookahead(x)
                    times[form].append(time.perf_counter() - t0)
            med = {k: 1e3 * statistics.median(v) for k, v in times.items()}
            same = "" if len(forms) == 1 else str(bool(torch.equal(out["numpy"], out["numba"])))
            cols = " ".join(f"{med[f]:16.2f}" for f in forms)
            ratio = f"  (x{med['numpy'] / med['numba']:.1f})" if "numba" in med else ""
            print(f"{len(x):>6} {med['geometry']:9.2f} {cols}  {same}{ratio}")
    set_lookahead_backend("numpy")


if __name__ == "__main__":
    main()
