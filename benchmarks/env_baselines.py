"""Baselines of the active-tracking environment: random, hold still, and the classic flight stack with three trackers.

Usage: python benchmarks/env_baselines.py [--seeds 10] [--scenes chase_car,vibration]
       [--policies random,hold_still,oracle,cpcf,nanotrack] [--out runs/env_baselines.jsonl]

Every policy flies the same seeds (1..N) of each scene in
:class:`sim.envs.ActiveTrackingEnv` with its defaults (128x96 observations,
terminated after 2 s with the target out of view). Per policy and scene it
prints the mean and 95 % interval (expanded bootstrap,
:func:`sim.experiments.stats.bootstrap_mean_ci`) over the seeds of

- the episode return;
- the in-frame ratio: frames with the target's centre in the image over the
  scene's frames (frames after an early termination count as out of view);
- the time to the first loss (the first frame with the target out of view),
  censored at the scene's duration when it never happens ("lost" says in how
  many episodes it did);

and the paired difference of each flight-stack policy's return from the
random policy's (same seeds). Each finished episode is appended to ``--out``
as a JSON line; a rerun skips the episodes already there.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401
from sim.envs import ActiveTrackingEnv, FlightStackPolicy  # noqa: E402
from sim.experiments.stats import bootstrap_mean_ci, paired_difference  # noqa: E402
from sim.seeds import stream  # noqa: E402

STACK_TRACKERS = ("oracle", "cpcf", "nanotrack")  # FlightStackPolicy with each
POLICIES = ("random", "hold_still") + STACK_TRACKERS


class RandomPolicy:
    """Uniform actions in [-1, 1], seeded by the episode."""

    def __init__(self, seed: int) -> None:
        self.rng = stream(seed, "env_random_policy")

    def reset(self, obs, info) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 6).astype(np.float32)


class HoldStill:
    """Action 0: hover where it is and hold the gimbal."""

    def reset(self, obs, info) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return np.zeros(6, np.float32)


def episode(scene: str, policy: str, seed: int) -> dict:
    """Fly one episode; its return, in-frame ratio, first loss, steps and wall time."""
    env = ActiveTrackingEnv(scene, tracker=policy if policy in STACK_TRACKERS and policy != "oracle" else None)
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    agent = (RandomPolicy(seed) if policy == "random" else HoldStill() if policy == "hold_still"
             else FlightStackPolicy(env, tracker=policy))
    agent.reset(obs, info)
    total, in_frame, first_loss, steps, crash = 0.0, 0, math.nan, 0, None
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(agent.act(obs, info))
        done = term or trunc
        total += r
        steps += 1
        in_frame += bool(info["in_frame"])
        if not info["in_frame"] and math.isnan(first_loss):
            first_loss = info["t"]
        crash = crash or info["crash"]
    n_steps = env.n_frames - 1  # the steps the scene has
    env.close()
    return {"scene": scene, "policy": policy, "seed": seed, "return": total, "in_frame_ratio": in_frame / n_steps,
            "first_loss_s": first_loss, "duration_s": n_steps / env.cfg.rates.camera_hz, "steps": steps,
            "terminated": bool(term), "crash": crash, "wall_s": time.perf_counter() - t0}


def _interval(values, label: str) -> str:
    v = np.asarray(values, float)
    lo, hi = bootstrap_mean_ci(v, stream(0, label)) if v.size > 1 else (math.nan, math.nan)
    return f"{v.mean():.2f} [{lo:.2f}, {hi:.2f}]"


def table(results: list[dict], scenes, policies) -> str:
    lines = ["| scene | policy | n | return | in-frame ratio | first loss, s | lost |", "|---|---|---|---|---|---|---|"]
    for scene in scenes:
        for policy in policies:
            rs = [r for r in results if r["scene"] == scene and r["policy"] == policy]
            if not rs:
                continue
            loss = [r["first_loss_s"] if math.isfinite(r["first_loss_s"]) else r["duration_s"] for r in rs]
            lost = sum(math.isfinite(r["first_loss_s"]) for r in rs)
            ret = _interval([r["return"] for r in rs], scene + policy + "r")
            lines.append(f"| {scene} | {policy} | {len(rs)} | {ret}"
                         f" | {_interval([r['in_frame_ratio'] for r in rs], scene + policy + 'f')}"
                         f" | {_interval(loss, scene + policy + 'l')} | {lost}/{len(rs)} |")
    return "\n".join(lines)


def paired_vs_random(results: list[dict], scenes, policies) -> str:
    lines = ["| scene | policy - random | n | mean return difference [95 %] | sign-flip p |", "|---|---|---|---|---|"]
    for scene in scenes:
        rand = {r["seed"]: r["return"] for r in results if r["scene"] == scene and r["policy"] == "random"}
        for policy in policies:
            if policy == "random":
                continue
            own = {r["seed"]: r["return"] for r in results if r["scene"] == scene and r["policy"] == policy}
            seeds = sorted(set(rand) & set(own))
            if len(seeds) < 2:
                continue
            d = paired_difference([own[s] - rand[s] for s in seeds], stream(0, scene + policy + "paired"))
            lines.append(f"| {scene} | {policy} | {d.n} | {d.mean_diff:.1f} [{d.ci_low:.1f}, {d.ci_high:.1f}] "
                         f"| {d.p_value:.4f} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--scenes", default="chase_car,vibration")
    parser.add_argument("--policies", default=",".join(POLICIES))
    parser.add_argument("--out", default="runs/env_baselines.jsonl")
    args = parser.parse_args()
    scenes, policies = args.scenes.split(","), args.policies.split(",")
    unknown = [p for p in policies if p not in POLICIES]
    if unknown or args.seeds < 1:
        print(f"env_baselines: unknown policy {unknown[0]!r} (known: {', '.join(POLICIES)})" if unknown
              else f"env_baselines: --seeds must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    results = [json.loads(line) for line in out.read_text().splitlines()] if out.exists() else []
    done = {(r["scene"], r["policy"], r["seed"]) for r in results}
    for scene in scenes:
        for seed in range(1, args.seeds + 1):
            for policy in policies:
                if (scene, policy, seed) in done:
                    continue
                r = episode(scene, policy, seed)
                results.append(r)
                with out.open("a") as f:
                    f.write(json.dumps(r) + "\n")
                print(f"{scene:10s} {policy:10s} seed {seed:2d}: return {r['return']:8.1f}  in-frame "
                      f"{r['in_frame_ratio']:.3f}  first loss {r['first_loss_s']:.2f} s  {r['steps']} steps "
                      f"{r['wall_s']:.0f} s", flush=True)
    results = [r for r in results if r["scene"] in scenes and r["policy"] in policies and r["seed"] <= args.seeds]
    print()
    print(table(results, scenes, policies))
    print()
    print(paired_vs_random(results, scenes, policies))
    return 0


if __name__ == "__main__":
    sys.exit(main())
