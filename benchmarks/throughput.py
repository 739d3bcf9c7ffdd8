"""Throughput of MRDamperForceTracking-v1 beside Gymnasium's references, all measured in the same run.

* single env (default Hammerstein plant, and the linear block) vs ``Pendulum-v1``: µs per ``env.step``
  through ``gymnasium.make`` (same wrappers), median of repeats; target ratio ≤ 1 (goal 0.7); and the same
  with each episode's reset spread over its steps (15000 for ours, 200 for Pendulum-v1);
* native vector env at N = 1024 vs Gymnasium's ``CartPoleVectorEnv`` at N = 1024: env-steps/s of
  stepping within episodes (target ours ≥ 0.5 × CartPole), and separately the time of one reset of all
  rows, median of 5 (each row's random draws and the first window of its series, :mod:`mr_env.episode`), for
  the default env and for random scenarios (:data:`RESET_SCENARIOS`); target ≤ 0.2 s;
* the training mix (:data:`TRAINING_MIX`: reachable reference, road, random multisine δ, random plant
  variation, 1.5 s) against the default env at the same N: one whole episode (reset and every step; target
  ≤ 1.5×), the env's first (it maps the episode arrays' pages) and a later one; the time the plant's memory
  of the rows' random motions takes alone (the default env's sine motion shares one; the training mix can
  cost no less); and the memory a reset of all rows allocates at its peak
  (tracemalloc) with the episode arrays it keeps (``--only-random`` runs this part alone, e.g. to compare two
  versions of the code);
* the cascade controller's compute per step (``predict`` on one observation, and per row on a batch of
  1024): the 10 kHz loop leaves 100 µs.

    python benchmarks/throughput.py --steps 20000 --repeats 5 --json docs/results/throughput.json
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import mr_env
from mr_env.results import write_json


def time_env(env_id: str, steps: int, repeats: int, **kwargs) -> tuple[float, float]:
    """Median µs per ``env.step`` over ``repeats`` runs of ``steps`` steps (resets excluded), and the same with
    each episode's reset spread over its steps (µs per step, amortised)."""
    env = gym.make(env_id, **kwargs)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    env.reset(seed=0)
    runs, resets = [], []
    for _ in range(repeats):
        done_steps, elapsed = 0, 0.0
        while done_steps < steps:
            t0 = time.perf_counter()
            n, ended = 0, False
            while done_steps + n < steps:
                _, _, term, trunc, _ = env.step(action)
                n += 1
                if term or trunc:
                    ended = True
                    break
            elapsed += time.perf_counter() - t0
            done_steps += n
            if ended:  # (also when the run's last step ended the episode: the next repeat needs a fresh one)
                t0 = time.perf_counter()
                env.reset()
                resets.append(time.perf_counter() - t0)
        runs.append(elapsed / steps * 1e6)
    if not resets:  # episodes longer than the run: time a few resets on their own
        for _ in range(3):
            t0 = time.perf_counter()
            env.reset()
            resets.append(time.perf_counter() - t0)
    episode = env.spec.max_episode_steps or env.unwrapped.n_steps
    env.close()
    step = float(np.median(runs))
    return step, step + float(np.median(resets)) / episode * 1e6


def time_vector(make, steps: int, repeats: int) -> float:
    """Median env-steps/s of a vector env over ``repeats`` runs of ``steps`` batched steps (autoresets in)."""
    venv = make()
    n = venv.num_envs
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    venv.reset(seed=0)
    venv.step(actions)  # warm-up
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            venv.step(actions)
        runs.append(steps * n / (time.perf_counter() - t0))
    venv.close()
    return float(np.median(runs))


#: Vector-env reset scenarios: the default env, and random references, δ and plant variation (the
#: training distribution's randomness) on the paper's sine motion and on the road.
RESET_SCENARIOS: dict[str, dict] = {
    "default": {},
    "random reference, δ, variation": {
        "reference": "random_multisine",
        "disturbance": "random_multisine",
        "plant_variation": "random",
    },
    "reachable, road, random δ, variation": {
        "reference": "reachable",
        "excitation": "road",
        "disturbance": "random_multisine",
        "plant_variation": "random",
    },
}
EPISODE_STEPS = 15000  # the default episode (1.5 s at 0.1 ms)
#: The RL training mix of issue 19 (1.5 s episodes, the default duration).
TRAINING_MIX = RESET_SCENARIOS["reachable, road, random δ, variation"]


def make_native(n: int, kwargs: dict):
    """The native vector env of ``n`` rows."""
    return gym.make_vec(mr_env.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def time_episodes(n: int, kwargs: dict, episodes: int = 2) -> list[float]:
    """Seconds for each of ``episodes`` whole episodes of all ``n`` rows in one vector env: a reset and every step,
    zero actions (after a warm-up reset). The first episode writes the env's episode arrays for the first time
    (the OS maps their pages then: 1.5 GiB for the training mix at 1024 rows); a later one is what a training
    run pays per episode."""
    venv = make_native(n, kwargs)
    venv.reset(seed=0)
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    steps = venv.unwrapped.n_steps if hasattr(venv, "unwrapped") else venv.n_steps
    out = []
    for episode in range(episodes):
        t0 = time.perf_counter()
        venv.reset(seed=1 + episode)
        for _ in range(steps):
            venv.step(actions)
        out.append(time.perf_counter() - t0)
    venv.close()
    return out


def reset_memory(n: int, kwargs: dict) -> dict[str, float]:
    """MiB a reset of all ``n`` rows allocates at its peak (tracemalloc, after a warm-up reset), and MiB the
    episode's arrays hold."""
    import tracemalloc

    venv = make_native(n, kwargs)
    venv.reset(seed=0)
    tracemalloc.start()
    venv.reset(seed=1)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    ep = venv.unwrapped.episode if hasattr(venv, "unwrapped") else venv.episode
    held = sum(a.nbytes for a in vars(ep).get("_base", {}).values())
    venv.close()
    return {"reset_peak_mib": peak / 2**20, "episode_arrays_mib": held / 2**20}


def memory_floor(n: int) -> float:
    """Seconds the Hammerstein plant's memory (its hysteresis units, :meth:`HammersteinPlant.memory`) takes over one
    training-mix episode of ``n`` rows: a random motion per row needs its own, where the default env's sine motion
    shares one. No episode of the training mix can cost less than this on top of the steps."""
    venv = make_native(n, TRAINING_MIX)
    venv.reset(seed=0)
    ep = venv.unwrapped.episode if hasattr(venv, "unwrapped") else venv.episode
    x, v = (np.ascontiguousarray(getattr(ep, k)[:, 1:].T) for k in ("x", "v"))  # the whole episode's motion
    plant = venv.unwrapped.plant if hasattr(venv, "unwrapped") else venv.plant
    t0 = time.perf_counter()
    plant.memory(x, v, state=np.zeros((n, plant.memory_size)))  # from rest, computed (not a cached column)
    seconds = time.perf_counter() - t0
    venv.close()
    return seconds


def random_scenarios(n: int) -> dict:
    """The training mix against the default env at ``n`` rows: reset, whole episodes (first and later), memory."""
    resets = {name: time_reset(n, kwargs) for name, kwargs in RESET_SCENARIOS.items()}
    # the default env's episodes are a few seconds and vary between runs on a shared machine: medians of 3 envs
    defaults = np.array([time_episodes(n, {}) for _ in range(3)])
    default_episode, default_later = (float(np.median(defaults[:, j])) for j in range(2))
    mix_episode, mix_later = time_episodes(n, TRAINING_MIX)
    floor = memory_floor(n)
    out = {
        "num_envs": n,
        "vector_reset_all_rows_s_by_scenario": resets,
        "training_mix": TRAINING_MIX,
        "training_mix_reset_s": resets["reachable, road, random δ, variation"],
        "default_episode_s": default_episode,
        "training_mix_episode_s": mix_episode,
        "ratio_training_mix_episode_over_default": mix_episode / default_episode,
        "default_later_episode_s": default_later,
        "training_mix_later_episode_s": mix_later,
        "ratio_training_mix_later_episode_over_default": mix_later / default_later,
        "training_mix_memory_run_s": floor,
        "ratio_memory_run_over_default_episode": floor / default_episode,
        "training_mix_memory": reset_memory(n, TRAINING_MIX),
        "default_memory": reset_memory(n, {}),
    }
    for name, seconds in resets.items():
        print(f"reset of all {n} rows, {name}: {seconds:.2f} s (target <= 0.2 s)")
    for which, d, m in (("first", default_episode, mix_episode), ("later", default_later, mix_later)):
        print(
            f"one whole episode of {n} rows ({which} in its env): default {d:.2f} s, training mix {m:.2f} s, "
            f"ratio {m / d:.2f} (target <= 1.5)"
        )
    print(
        f"of which the plant's memory of {n} random motions alone: {floor:.2f} s, "
        f"{floor / default_episode:.2f}× the default episode (the default env shares one memory)"
    )
    for name in ("default", "training_mix"):
        m = out[f"{name}_memory"]
        print(
            f"memory of a reset of {n} rows, {name}: peak {m['reset_peak_mib']:.0f} MiB allocated, "
            f"episode arrays {m['episode_arrays_mib']:.0f} MiB"
        )
    return out


def time_reset(n: int, kwargs: dict, repeats: int = 5) -> float:
    """Median seconds of ``repeats`` resets of all ``n`` rows of the native vector env (after a first, warm-up
    reset; each reset draws new episodes)."""
    venv = make_native(n, kwargs)
    venv.reset(seed=0)
    runs = []
    for seed in range(1, repeats + 1):
        t0 = time.perf_counter()
        venv.reset(seed=seed)
        runs.append(time.perf_counter() - t0)
    venv.close()
    return float(np.median(runs))


def time_policy(n: int, steps: int, repeats: int) -> float:
    """Median µs per ``CascadePolicy.predict`` call divided by the batch size ``n``."""
    from controllers.cascade import CascadePolicy

    venv = gym.make_vec(mr_env.ENV_ID, num_envs=n)
    policy = CascadePolicy.from_env(venv)
    obs, _ = venv.reset(seed=0)
    obs = obs[0] if n == 1 else obs
    action, state = policy.predict(obs, None, np.ones(n, dtype=bool))
    start = np.zeros(n, dtype=bool)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            action, state = policy.predict(obs, state, start)
        runs.append((time.perf_counter() - t0) / steps / n * 1e6)
    return float(np.median(runs))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20000, help="steps per repeat (default 20000)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; the median is reported (default 5)")
    parser.add_argument("--num-envs", type=int, default=1024, help="vector env batch size (default 1024)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.add_argument("--only-random", action="store_true", help="only the resets, episodes and memory")
    args = parser.parse_args(argv)
    # one BLAS thread, as in mrdamper evaluate: the env's products are small and per row, and a second thread only
    # contends with the run on a 2-core machine
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")
    if args.only_random:
        result = {**random_scenarios(args.num_envs), "python": platform.python_version()}
        if args.json:
            write_json(args.json, result)
        return 0

    parser_steps = args.steps
    pendulum, pendulum_amortised = time_env("Pendulum-v1", parser_steps, args.repeats)
    ours, ours_amortised = time_env(mr_env.ENV_ID, parser_steps, args.repeats)
    linear, _ = time_env(
        mr_env.ENV_ID, parser_steps, args.repeats, plant="linear", reference="sine", disturbance="paper"
    )
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    vec_steps = max(200, parser_steps // 20)
    cartpole = time_vector(lambda: CartPoleVectorEnv(num_envs=args.num_envs), vec_steps, args.repeats)
    vector = time_vector(lambda: gym.make_vec(mr_env.ENV_ID, num_envs=args.num_envs), vec_steps, args.repeats)
    random = random_scenarios(args.num_envs)
    reset_s = random["vector_reset_all_rows_s_by_scenario"]["default"]
    cascade_1 = time_policy(1, max(1000, parser_steps // 4), args.repeats)
    cascade_n = time_policy(args.num_envs, max(50, parser_steps // 200), args.repeats)
    result = {
        "pendulum_us_per_step": pendulum,
        "mrdamper_hammerstein_us_per_step": ours,
        "mrdamper_linear_us_per_step": linear,
        "ratio_hammerstein_over_pendulum": ours / pendulum,
        "ratio_linear_over_pendulum": linear / pendulum,
        "num_envs": args.num_envs,
        "cartpole_vector_steps_per_s": cartpole,
        "mrdamper_vector_steps_per_s": vector,
        "ratio_vector_over_cartpole": vector / cartpole,
        "vector_reset_all_rows_s": reset_s,
        **random,
        "reset_scenarios": RESET_SCENARIOS,
        "pendulum_us_per_step_with_resets": pendulum_amortised,
        "mrdamper_hammerstein_us_per_step_with_resets": ours_amortised,
        "ratio_with_resets": ours_amortised / pendulum_amortised,
        "episode_steps": EPISODE_STEPS,
        "cascade_us_per_step_single": cascade_1,
        "cascade_us_per_step_per_row_batched": cascade_n,
        "steps": args.steps,
        "repeats": args.repeats,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    print(f"{'single env':<48} {'µs/step':>10}")
    print(f"{'Pendulum-v1':<48} {pendulum:>10.2f}")
    print(f"{mr_env.ENV_ID + ' (hammerstein, default)':<48} {ours:>10.2f}   ratio {ours / pendulum:.2f} (target <= 1)")
    print(f"{mr_env.ENV_ID + ' (linear, sine, δ)':<48} {linear:>10.2f}   ratio {linear / pendulum:.2f}")
    print(
        f"{'with each reset spread over its episode':<48} {ours_amortised:>10.2f}   ratio "
        f"{ours_amortised / pendulum_amortised:.2f} (Pendulum-v1 {pendulum_amortised:.2f})"
    )
    print(f"\n{'vector env, N = ' + str(args.num_envs):<48} {'steps/s':>10}")
    print(f"{'CartPoleVectorEnv':<48} {cartpole:>10.3g}")
    print(
        f"{mr_env.ENV_ID + ' (native vector, within episodes)':<48} {vector:>10.3g}   "
        f"ratio {vector / cartpole:.2f} (target >= 0.5)"
    )
    print(
        f"\ncascade policy: {cascade_1:.1f} µs/step (one observation), "
        f"{cascade_n:.2f} µs/step per row at N = {args.num_envs}"
    )
    print("(the 10 kHz loop leaves 100 µs per step)")
    if args.json:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
