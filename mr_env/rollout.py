"""The episode runner and per-episode metrics every evaluation shares (``mrdamper evaluate``, training's
periodic evaluation, benchmarks).

:func:`run_policy` runs one episode on every row of a vector env with Stable-Baselines3's ``predict``
protocol (``action, state = policy.predict(obs, state, episode_start, deterministic=True)``), so an SB3 model
and a model-based policy are measured alike, and keeps the traces (:class:`Episode`, physical units: N, A,
m/s). :func:`episode_metrics` gives per row: the return (sum of rewards), max |e| and RMSE (N) of
e = F*_feasible - F after ``settle`` s, RMSE relative to the reference's RMS, the fraction of steps the current
is at 0 A or I_max (saturation), the fraction of time the raw reference was infeasible, and the policy's
compute time per step and env (µs).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector.utils import batch_space

from mr_env.metrics import tracking_metrics

#: the per-episode metrics :func:`episode_metrics` returns, in order
METRICS = ("return", "max_error", "rmse", "relative_rmse", "saturation", "infeasible", "policy_us")


@dataclass
class Episode:
    """Traces of one evaluated batch (time-major (T, n)) and the per-episode metrics."""

    t: np.ndarray
    reference: np.ndarray
    reference_raw: np.ndarray
    force: np.ndarray
    current: np.ndarray
    velocity: np.ndarray
    rewards: np.ndarray
    policy_us: float
    infeasible: np.ndarray


def run_policy(venv: Any, policy: Any, seed: int = 0, progress: Callable[[int], Any] | None = None) -> Episode:
    """One episode on every row of the vector env (or a :class:`VectorEnvBatch`) with SB3's predict protocol;
    returns the traces. ``progress(k)`` is called every :data:`PROGRESS_STEPS` steps with the steps done since
    its last call (and with the rest at the end)."""
    obs, infos = venv.reset(seed=seed)
    n, T = venv.num_envs, venv.n_steps
    out = {k: np.empty((T, n)) for k in _TRACES}
    episodes = getattr(venv, "episodes", None) or [venv.episode]
    # the series as far as the steps have evaluated them (reading ``episode.reference_raw`` would evaluate the
    # whole episode at once)
    raw, vel = ([e.views[k] for e in episodes] for k in ("reference_raw", "v"))
    state, start = None, np.ones(n, dtype=bool)
    spent = 0.0
    for k in range(T):
        tic = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        spent += time.perf_counter() - tic
        start = np.zeros(n, dtype=bool)
        obs, reward, _, _, infos = venv.step(np.asarray(action, dtype=np.float32).reshape(n, 1))
        out["rewards"][k] = reward
        out["force"][k] = infos["force"]
        out["reference"][k] = infos["reference"]
        out["current"][k] = infos["action_physical"]
        _column(out["reference_raw"][k], raw, k + 1)
        _column(out["velocity"][k], vel, k + 1)
        if progress is not None and (k + 1) % PROGRESS_STEPS == 0:
            progress(PROGRESS_STEPS)
    if progress is not None and T % PROGRESS_STEPS:
        progress(T % PROGRESS_STEPS)
    infeasible = np.concatenate([e.infeasible for e in episodes])
    return Episode(t=venv.config.t_grid[1:], policy_us=spent / (T * n) * 1e6, infeasible=infeasible, **out)


#: steps between two calls of :func:`run_policy`'s ``progress``
PROGRESS_STEPS = 500


def _column(out: np.ndarray, series: list[np.ndarray], k: int) -> None:
    """Sample ``k`` of the (rows, T + 1) ``series`` one after the other into ``out``."""
    i = 0
    for s in series:
        out[i : i + s.shape[0]] = s[:, k]
        i += s.shape[0]


_TRACES = ("reference", "reference_raw", "force", "current", "velocity", "rewards")


def episode_rows(ep: Episode, rows: np.ndarray, policy_us: float | None = None) -> Episode:
    """The rows ``rows`` (indices) of the batch ``ep`` as an episode of their own (copies of its traces), with
    ``policy_us`` as its compute time per step and row (default the batch's)."""
    traces = {f: getattr(ep, f)[:, rows] for f in _TRACES}
    us = ep.policy_us if policy_us is None else float(policy_us)
    return Episode(t=ep.t, policy_us=us, infeasible=ep.infeasible[rows], **traces)


def split_episode(ep: Episode, sizes: list[int]) -> list[Episode]:
    """The batch ``ep`` as the episodes of consecutive row blocks of ``sizes`` rows (views of its traces)."""
    out, i = [], 0
    for m in sizes:
        cols = slice(i, i + m)
        traces = {f: getattr(ep, f)[:, cols] for f in _TRACES}
        out.append(Episode(t=ep.t, policy_us=ep.policy_us, infeasible=ep.infeasible[cols], **traces))
        i += m
    return out


class VectorEnvBatch:
    """Native vector envs of one controller interface stepped as one batch, their rows side by side in order
    (several scenarios under one batched ``predict``): ``reset(seed=s)`` resets every env with seed s (its rows
    s, s + 1, … as on its own; an env of ``blocks`` equal blocks of rows seeds each block so), so each block's
    rows are the episodes it gives alone. Attributes not defined here are the first env's: the interface a
    policy reads (sample time, observation scales, action range, I_max, G(s), the episode length), which every
    env must share.

    Args:
        envs: the native vector envs (``MRDamperForceTrackingVectorEnv``).
        blocks: per env, the number of equally seeded blocks its rows form (default 1 each; e.g. the
            scenarios of a :class:`mr_env.signals.RowExcitations` env).
        copies: per env, the number of equal copies its rows form (default 1 each): the rows of copy c > 0 run
            the episodes of copy 0's rows (``reset(options={"episode_of": ...})``), e.g. one copy per
            controller (:class:`RowPolicies`); each copy is a whole number of ``blocks``.
    """

    #: what every env of a batch must share
    INTERFACE = ("ts", "obs_scales", "action_low", "action_high", "current_max", "linear_params", "n_steps")

    def __init__(self, envs: list[Any], blocks: list[int] | None = None, copies: list[int] | None = None) -> None:
        if not envs:
            raise ValueError("VectorEnvBatch needs at least one vector env")
        self.envs = list(envs)
        self.blocks = [1] * len(self.envs) if blocks is None else [int(b) for b in blocks]
        self.copies = [1] * len(self.envs) if copies is None else [int(c) for c in copies]
        if len(self.blocks) != len(self.envs) or any(
            b < 1 or e.num_envs % b for e, b in zip(self.envs, self.blocks, strict=False)
        ):
            raise ValueError(
                f"blocks must give, per env, a positive number of equal row blocks that divides its rows; got "
                f"{blocks!r} for envs of {[e.num_envs for e in self.envs]} rows"
            )
        if len(self.copies) != len(self.envs) or any(
            c < 1 or b % c for b, c in zip(self.blocks, self.copies, strict=False)
        ):
            raise ValueError(
                f"copies must give, per env, a positive number of copies that divides its blocks ({self.blocks}); "
                f"got {copies!r}"
            )
        first = self.envs[0]
        for e in self.envs[1:]:
            differ = [a for a in self.INTERFACE if getattr(e, a, None) != getattr(first, a, None)]
            if differ:
                raise ValueError(
                    f"the envs of a batch must share the controller interface; they differ in {', '.join(differ)}"
                )
        self.sizes = [int(e.num_envs) for e in self.envs]
        self.num_envs = sum(self.sizes)
        self.episodes = [e.episode for e in self.envs]
        self.single_observation_space = first.single_observation_space
        self.single_action_space = first.single_action_space
        self.observation_space = batch_space(first.single_observation_space, self.num_envs)
        self.action_space = batch_space(first.single_action_space, self.num_envs)
        bounds = np.cumsum([0, *self.sizes])
        self._slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "envs":
            raise AttributeError(name)
        return getattr(self.envs[0], name)

    @property
    def unwrapped(self) -> VectorEnvBatch:
        return self

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        results = []
        for e, b, c in zip(self.envs, self.blocks, self.copies, strict=True):
            block = e.num_envs // b
            seeds = seed if b == 1 or seed is None else [int(seed) + i for i in range(block)] * b
            opts = dict(options or {})
            if c > 1:  # copy c's row j runs copy 0's row j's episode
                opts["episode_of"] = np.arange(e.num_envs) % (e.num_envs // c)
            results.append(e.reset(seed=seeds, options=opts or None))
        return self._joined(results, 1)

    def rows_of_copy(self, c: int) -> np.ndarray:
        """The batch's rows (indices) of copy ``c`` of every env, env by env."""
        out, start = [], 0
        for n, copies in zip(self.sizes, self.copies, strict=True):
            per = n // copies
            out.append(start + c * per + np.arange(per))
            start += n
        return np.concatenate(out)

    def env_rows(self, rows: np.ndarray) -> list[tuple[Any, int]]:
        """(env, row within it) of the batch's rows ``rows``."""
        bounds = np.cumsum([0, *self.sizes])
        out = []
        for r in np.asarray(rows, dtype=int):
            j = int(np.searchsorted(bounds, r, side="right") - 1)
            out.append((self.envs[j], int(r - bounds[j])))
        return out

    def step(self, actions: np.ndarray):
        actions = np.asarray(actions)
        return self._joined([e.step(actions[sl]) for e, sl in zip(self.envs, self._slices, strict=True)], 4)

    @staticmethod
    def _joined(results: list[tuple], n_arrays: int) -> tuple:
        """The envs' results side by side: the first ``n_arrays`` items concatenated, then the infos key by key."""
        arrays = [np.concatenate([r[j] for r in results]) for j in range(n_arrays)]
        infos = {key: np.concatenate([r[-1][key] for r in results]) for key in results[0][-1]}
        return (*arrays, infos)

    def close(self) -> None:
        for e in self.envs:
            e.close()


def episode_metrics(ep: Episode, settle: float, current_max: float | None) -> list[dict[str, float]]:
    """Per-row metrics of an evaluated batch (see the module docstring); ``settle`` in s, ``current_max`` in A
    (None: the plant is not current-driven, saturation is NaN)."""
    window = (settle, float(ep.t[-1]))
    rows = []
    for j in range(ep.force.shape[1]):
        m = tracking_metrics(ep.t, ep.reference[:, j], ep.force[:, j], window)
        cur = ep.current[:, j]
        sat = float(np.mean((cur <= 1e-9) | (cur >= current_max - 1e-9))) if current_max else float("nan")
        rows.append(
            {
                "return": float(ep.rewards[:, j].sum()),
                "max_error": m["max_error"],
                "rmse": m["rmse"],
                "relative_rmse": m["relative_rmse"],
                "saturation": sat,
                "infeasible": float(ep.infeasible[j]),
                "policy_us": ep.policy_us,
            }
        )
    return rows


class BatchRows:
    """Some rows of a :class:`VectorEnvBatch` as the env a policy is built for and runs on: ``num_envs`` and the
    spaces are the rows', ``env_rows`` names each row's (env, row), everything else is the batch's (its
    interface). A policy built on it sees only its rows' observations (:class:`RowPolicies`)."""

    def __init__(self, batch: VectorEnvBatch, rows: np.ndarray) -> None:
        self.batch = batch
        self.rows = np.asarray(rows, dtype=int)
        self.num_envs = int(self.rows.size)
        self.env_rows = batch.env_rows(self.rows)
        self.observation_space = batch_space(batch.single_observation_space, self.num_envs)
        self.action_space = batch_space(batch.single_action_space, self.num_envs)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in ("batch", "rows"):
            raise AttributeError(name)
        return getattr(self.batch, name)

    @property
    def unwrapped(self) -> BatchRows:
        return self


class PolicyPool:
    """One policy run once per step for several holders' rows of a batch (:class:`RowPolicies`, ``pool=True``).

    A policy made by :func:`controllers.registry.make_policy` whose class is ``poolable`` carries a ``pool_key``:
    its name and its env's controller interface, everything its configuration depends on. Several policies with
    one key (the ``cascade`` and the residual agents' cascade bases of ``mrdamper evaluate``) are the same
    controller on different rows; the pool runs the first of them on all their rows in one call per step. Its
    rows are computed independently of each other (elementwise, the same numbers at any batch size), so every
    row's numbers are those its holder gives alone, and the per-call cost is paid once instead of per holder.

    Args:
        policy: the controller the pool runs.
        parts: the batch rows of each holder.
    """

    def __init__(self, policy: Any, parts: list[np.ndarray]) -> None:
        self.policy = policy
        self.parts = [np.asarray(p, dtype=int) for p in parts]
        self.rows = np.concatenate(self.parts)
        self.bounds = np.cumsum([0, *(p.size for p in self.parts)])
        self.spent = 0.0  # s
        self._state: Any = None
        self._obs: np.ndarray | None = None  # None until the first step
        self._start = self._action = np.zeros(0)
        self._served = np.zeros(len(self.parts), dtype=bool)

    def step(self, observation: np.ndarray, episode_start: np.ndarray) -> None:
        """Act on the batch's observations (n, d) and episode starts (n,) for every holder's rows."""
        self._obs = observation[self.rows]
        self._start = episode_start[self.rows]
        tic = time.perf_counter()
        action, self._state = self.policy.predict(self._obs, self._state, self._start, deterministic=True)
        self.spent += time.perf_counter() - tic
        self._action = np.asarray(action, dtype=np.float32).reshape(-1, 1)
        self._served[:] = False

    def action(self, j: int) -> np.ndarray:
        """Holder ``j``'s actions (rows, 1) at the last :meth:`step`."""
        return self._action[self.bounds[j] : self.bounds[j + 1]]

    def member(self, j: int) -> PoolMember:
        """A stand-in for holder ``j``'s own copy of the policy (e.g. a residual agent's base)."""
        return PoolMember(self, j)

    def serve(self, j: int, observation: Any, episode_start: Any) -> np.ndarray:
        """Holder ``j``'s actions, once per step, for exactly the observations and starts the pool acted on."""
        a, b = self.bounds[j], self.bounds[j + 1]
        obs = np.asarray(observation)
        start = np.ones(b - a, dtype=bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
        if (
            self._obs is None
            or self._served[j]
            or not np.array_equal(obs.reshape(b - a, -1), self._obs[a:b])
            or not np.array_equal(start, self._start[a:b])
        ):
            raise RuntimeError(
                f"a pooled {type(self.policy).__name__} was called with other observations or episode starts than "
                "the batch's at this step (or twice in one step): a pooled policy serves its holder's rows once per "
                "step, as RowPolicies calls them"
            )
        self._served[j] = True
        return self.action(j)


class PoolMember:
    """Holder ``j``'s view of a :class:`PolicyPool`: SB3's ``predict``, answered from the pool's step."""

    def __init__(self, pool: PolicyPool, j: int) -> None:
        self.pool, self.j = pool, int(j)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        action = self.pool.serve(self.j, observation, episode_start)
        return (action[0] if np.ndim(observation) == 1 else action.copy()), None


class RowPolicies:
    """Several policies on disjoint rows of one batch, as one policy with SB3's ``predict``: each gets its rows'
    observations, episode starts and its own state, and times its own calls (:attr:`spent`, s).

    With ``pool=True``, policies that are the same controller (one ``pool_key``: a poolable policy made by name
    for this batch), and residual bases (a policy's ``base``) that are, run as one :class:`PolicyPool` each: one
    call per step on all their rows. Each holder is charged the pool's time in proportion to its rows.

    Args:
        policies: (policy, rows) pairs; the rows (indices into the batch) of all of them cover it exactly once.
        pool: run the policies and bases that share a ``pool_key`` as one.
    """

    def __init__(self, policies: list[tuple[Any, np.ndarray]], pool: bool = False) -> None:
        self.policies = [(p, np.asarray(rows, dtype=int)) for p, rows in policies]
        covered = np.sort(np.concatenate([rows for _, rows in self.policies]))
        if not np.array_equal(covered, np.arange(covered.size)):
            raise ValueError("RowPolicies: the policies' rows must cover the batch's rows exactly once")
        self.n = int(covered.size)
        self._own = [0.0] * len(self.policies)
        self.pools: list[PolicyPool] = []
        #: policy index -> (pool, holder index) where the policy itself is pooled (the pool answers for it)
        self._pooled: dict[int, tuple[PolicyPool, int]] = {}
        self._charged: list[list[tuple[PolicyPool, int]]] = [[] for _ in self.policies]
        if pool:
            self._make_pools()

    def _make_pools(self) -> None:
        holders: dict[Any, list[tuple[int, bool, Any]]] = {}  # key -> (policy index, is a base, the controller)
        for j, (policy, _) in enumerate(self.policies):
            base = getattr(policy, "base", None)
            for part, is_base in ((policy, False), (base, True)):
                key = getattr(part, "pool_key", None)  # (a PoolMember has none: already pooled)
                if key is not None:
                    holders.setdefault(key, []).append((j, is_base, part))
        for members in holders.values():
            if len(members) < 2:
                continue
            pool = PolicyPool(members[0][2], [self.policies[j][1] for j, _, _ in members])
            self.pools.append(pool)
            for h, (j, is_base, _) in enumerate(members):
                self._charged[j].append((pool, h))
                if is_base:
                    self.policies[j][0].base = pool.member(h)
                else:
                    self._pooled[j] = (pool, h)

    @property
    def spent(self) -> list[float]:
        """Each policy's compute time (s): its own calls and its share of its pools' (by rows)."""
        out = list(self._own)
        for j, charged in enumerate(self._charged):
            for pool, h in charged:
                out[j] += pool.spent * pool.parts[h].size / pool.rows.size
        return out

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None, deterministic=True
    ) -> tuple[np.ndarray, list[Any]]:
        obs = np.asarray(observation)
        start = np.ones(self.n, dtype=bool) if episode_start is None else np.asarray(episode_start, bool)
        states = state if state is not None else [None] * len(self.policies)
        for pool in self.pools:
            pool.step(obs, start)
        action = np.empty((self.n, 1), dtype=np.float32)
        out = []
        for j, (policy, rows) in enumerate(self.policies):
            pooled = self._pooled.get(j)
            if pooled is not None:
                action[rows] = pooled[0].action(pooled[1])
                out.append(None)
                continue
            tic = time.perf_counter()
            a, s = policy.predict(obs[rows], state=states[j], episode_start=start[rows], deterministic=deterministic)
            self._own[j] += time.perf_counter() - tic
            action[rows] = np.asarray(a, dtype=np.float32).reshape(rows.size, 1)
            out.append(s)
        return action, out
