"""Crafted inputs (issue 30): files a user may be handed run no code and allocate nothing absurd.

Each case asserts the clear error (what was refused, how to opt in where that is legitimate) and that the
payload's side effect (a file it would create) never happened; where an opt-in exists, a control shows that
the payload is live, so that a check which could not fail would be noticed.
"""

from __future__ import annotations

import base64
import json
import math
import os
import pickle
import re
import shutil
import subprocess
import sys
import textwrap
import tracemalloc
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mr_env  # noqa: F401  (registers the env)
from agents.folders import ACTOR_FILE, MODEL_FILE, STATS_FILE, PickleTrustWarning, read_stats
from agents.hyperparameters import HYPERPARAMS, load_hyperparams, parse_setting
from agents.policy import AgentPolicy
from agents.shipped import TRAINED
from mr_env.identification.data import DataFormatError
from mr_env.identification.dataset_format import NPZ_FORMAT, UNITS_SI_STRING, read_dataset
from mr_env.plants.model_file import load_model
from mr_env.safety import MAX_NPZ_BYTES_ENV, mask_credentials, read_npz
from mrdamper.cli import main

ENV_ID = "MRDamperForceTracking-v0"
#: the issue's payload: a way out of eval's empty builtins to os.system
PAYLOAD = (
    "[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == 'catch_warnings'][0]()"
    "._module.__builtins__['__import__']('os').system('touch pwned-mrdamper') or dict()"
)
ROOT = Path(__file__).resolve().parents[1]


class Touch:
    """A pickle payload: unpickling it creates the file ``path`` (what an attacker's code would do)."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


# ---- hyperparameter files --------------------------------------------------------------------------------
def test_the_issues_yaml_is_refused_and_runs_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (HYPERPARAMS / "sac.yml").read_text()
    assert "policy_kwargs:" in text
    crafted = tmp_path / "crafted.yml"
    lines = [
        f'  policy_kwargs: "{PAYLOAD}"' if ln.strip().startswith("policy_kwargs:") else ln for ln in text.splitlines()
    ]
    crafted.write_text("\n".join(lines) + "\n")
    assert load_hyperparams("sac", crafted)["policy_kwargs"] == PAYLOAD
    argv = ["train", "--algo", "sac", "--config", str(crafted), "--timesteps", "200", "--n-envs", "1", "--out", "run"]
    with pytest.raises(SystemExit, match=r"policy_kwargs: a BoolOp expression: .* refused .*never evaluated.*accepted"):
        main([*argv, "--no-progress"])
    assert not (tmp_path / "pwned-mrdamper").exists() and not (tmp_path / "run" / "agent.zip").exists()
    # control: the payload is live under the eval the trainer used to call (in this tmp folder)
    eval(PAYLOAD, {"__builtins__": {}}, {"dict": dict})  # noqa: S307
    assert (tmp_path / "pwned-mrdamper").exists()


@pytest.mark.parametrize(
    ("text", "refused"),
    [
        ("__import__('os').system('true')", "a call: \"__import__('os').system('true')\""),
        ("dict(x=open('f', 'w'))", "a call: \"open('f', 'w')\""),
        ("dict(activation_fn=nn.Module)", "not an activation: 'nn.Module'"),
        ("dict(optimizer_class=RMSpropTFLike)", "the name 'RMSpropTFLike'"),
        ("dict(net_arch=[64] * 10**9)", "a BinOp expression"),
        ("dict(**kw)", "key=value arguments only"),
        ("nn.ReLU.__subclasses__", "the attribute 'nn.ReLU.__subclasses__'"),
        ("lambda: 0", "a Lambda expression"),
        ("dict(net_arch=[64,", "cannot read"),
        ("[" * 5000 + "]" * 5000, "too many nested parentheses"),
    ],
)
def test_hyperparameter_strings_outside_the_allow_list_are_refused(text, refused):
    with pytest.raises(ValueError, match="policy_kwargs: ") as info:
        parse_setting(text, "policy_kwargs")
    assert refused in str(info.value) and "accepted: numbers, strings" in str(info.value)


def test_rl_zoo_settings_parse_to_what_they_mean():
    import torch.nn as nn

    zoo = {  # as rl-zoo3's own hyperparameter files write them
        "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256], vf=[256]))": dict(
            log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256], vf=[256])
        ),
        "{'norm_obs': True, 'norm_reward': False}": {"norm_obs": True, "norm_reward": False},
        "dict(net_arch=[400, 300], n_critics=2)": {"net_arch": [400, 300], "n_critics": 2},
        "dict(use_expln=True, activation_fn=nn.Tanh, net_arch=[dict(pi=[64], vf=[64])], log_std_init=-1e-1)": {
            "use_expln": True,
            "activation_fn": nn.Tanh,
            "net_arch": [{"pi": [64], "vf": [64]}],
            "log_std_init": -0.1,
        },  # fmt: skip
        "dict(net_arch=(64, 64), squash_output=None, x=+1.5)": {"net_arch": (64, 64), "squash_output": None, "x": 1.5},
    }
    for text, expected in zoo.items():
        assert parse_setting(text, "policy_kwargs") == expected
    assert parse_setting(True, "normalize") is True  # not a string: as it is


def test_every_shipped_hyperparameter_file_still_loads():
    """Every string of every YAML in agents/hyperparams parses to what the trainer's former eval gave, and the
    file's algorithm takes its settings."""
    import torch.nn as nn

    from agents.folders import ALGORITHMS, algorithm
    from agents.hyperparameters import split_hyperparams

    files = sorted(HYPERPARAMS.glob("*.yml"))
    assert len(files) >= 8
    for path in files:
        algo = max((a for a in ALGORITHMS if a in path.stem), key=len)
        hp = load_hyperparams(algo, path)
        for key, text in hp.items():
            if isinstance(text, str) and text.lstrip().startswith(("dict(", "{", "[")):
                assert parse_setting(text, key) == eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn}), path  # noqa: S307
        split_hyperparams(algorithm(algo), hp)


# ---- agent folders -----------------------------------------------------------------------------------------
def _payload_zip(source: Path, dest: Path, marker: Path) -> None:
    """``source``'s SB3 zip with a cloudpickle payload among its class parameters (SB3 unpickles each one)."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "data":
                d = json.loads(data)
                d["payload"] = {
                    ":type:": "<class 'x'>",
                    ":serialized:": base64.b64encode(pickle.dumps(Touch(marker))).decode(),
                }
                data = json.dumps(d).encode()
            zout.writestr(item, data)


def _crafted_folder(tmp_path: Path, marker: Path, with_actor: bool) -> Path:
    """dagger's agent.json (and actor.npz, re-keyed to the crafted zip as its author could) beside a zip and a
    vecnormalize.pkl that both carry the payload."""
    folder = tmp_path / ("with-actor" if with_actor else "bare")
    folder.mkdir()
    shutil.copyfile(TRAINED / "v0" / "dagger" / "agent.json", folder / "agent.json")
    _payload_zip(TRAINED / "v0" / "dagger" / MODEL_FILE, folder / MODEL_FILE, marker)
    (folder / STATS_FILE).write_bytes(pickle.dumps(Touch(marker)))
    if with_actor:
        import hashlib

        arrays = read_npz(TRAINED / "v0" / "dagger" / ACTOR_FILE)
        arrays["zip_sha256"] = np.array(hashlib.sha256((folder / MODEL_FILE).read_bytes()).hexdigest())
        np.savez(folder / ACTOR_FILE, **arrays)
    return folder


def test_an_agent_folder_with_payloads_runs_nothing_by_default(tmp_path):
    marker = tmp_path / "pwned-agent"
    env = gym.make(ENV_ID, duration=0.005)
    bare, with_actor = _crafted_folder(tmp_path, marker, False), _crafted_folder(tmp_path, marker, True)
    with pytest.raises(ValueError, match=r"has no actor.npz.*through pickle.*opt in with trust=True .*--trust-pickle"):
        AgentPolicy.load(bare, env)
    with pytest.raises(ValueError, match=r"vecnormalize.pkl loads through pickle.*refused by default.*trust=True"):
        read_stats(bare)
    with pytest.raises(SystemExit, match=r"has no actor.npz.*--trust-pickle"):
        main(["evaluate", "--agent", f"x={bare}", "--policies", "pid", "--seeds", "1", "--no-plots", "--quiet"])
    with pytest.raises(SystemExit, match=r"--resume: the run in .* loads through pickle.*--trust-pickle"):
        main(["train", "--algo", "td3", "--resume", "--out", str(bare)])
    from mrdamper.evaluate import load_agent

    with pytest.raises(ValueError, match=r"an SB3 zip loads through pickle.*mrdamper evaluate --trust-pickle"):
        load_agent(f"x=TD3:{bare / MODEL_FILE}")
    from agents.ship import main as ship_main

    with pytest.raises(SystemExit, match=r"agent.zip loads through pickle.*python -m agents.ship --trust-pickle"):
        ship_main(["--actor-files", str(bare)])
    # the deterministic actions come from actor.npz; what needs the zip says so and loads nothing
    policy = AgentPolicy.load(with_actor, env)
    action, _ = policy.predict(np.zeros(8, np.float32), None, True)
    assert np.isfinite(action).all()
    with pytest.raises(ValueError, match=r"loaded without pickle.*stochastic actions.*trust=True"):
        policy.predict(np.zeros(8, np.float32), None, True, deterministic=False)
    assert not marker.exists()
    # control: opting in runs the payload (of the pickle, then of the zip)
    with pytest.warns(PickleTrustWarning, match="runs the code"), pytest.raises(ValueError):
        read_stats(bare, trust=True)
    assert marker.exists()
    marker.unlink()
    with pytest.warns(PickleTrustWarning):
        try:
            AgentPolicy.load(with_actor, env, trust=True).model.policy  # noqa: B018
        except ValueError:
            pass  # whether SB3 then takes the zip or not, its payload has run
    assert marker.exists()
    env.close()


def test_an_actor_file_written_for_another_zip_is_refused_without_trust(tmp_path):
    folder = tmp_path / "other"
    shutil.copytree(TRAINED / "v0" / "dagger", folder)
    shutil.copyfile(TRAINED / "v0" / "dagger-s1" / MODEL_FILE, folder / MODEL_FILE)
    with pytest.raises(ValueError, match=r"written for another agent.zip .*refused.*--actor-files --trust-pickle"):
        AgentPolicy.load(folder, gym.make(ENV_ID, duration=0.005))


def test_an_agent_loads_from_agent_json_and_actor_npz_alone(tmp_path):
    folder = tmp_path / "alone"
    folder.mkdir()
    for name in ("agent.json", ACTOR_FILE):
        shutil.copyfile(TRAINED / "v0" / "residual-td3" / name, folder / name)
    venv = gym.make_vec(ENV_ID, num_envs=2, duration=0.02)
    alone, shipped = AgentPolicy.load(folder, venv), AgentPolicy.load(TRAINED / "v0" / "residual-td3", venv)
    obs, _ = venv.reset(seed=1)
    start = np.ones(2, bool)
    for _ in range(50):
        a, _ = alone.predict(obs, None, start)
        b, _ = shipped.predict(obs, None, start)
        assert np.array_equal(a, b)
        start[:] = False
        obs, *_ = venv.step(a)
    with pytest.raises(ValueError, match=r"has no agent.zip: only its deterministic actions"):
        AgentPolicy.load(folder, venv, trust=True).model.policy  # noqa: B018


PROBE = textwrap.dedent(
    """
    import json, pickle, sys
    calls, jit_cache = [], []
    for name in ("load", "loads"):
        def spy(*a, _real=getattr(pickle, name), _name=name, **k):
            # Numba reads its own on-disk JIT cache (index and compiled code, written beside the package's
            # .pyc files) through pickle: counted apart, it is no file a user or an agent folder hands in
            caller = sys._getframe(1).f_globals.get("__name__", "")
            (jit_cache if caller.startswith("numba.") else calls).append("pickle." + _name)
            return _real(*a, **k)
        setattr(pickle, name, spy)
    class Unpickler(pickle.Unpickler):
        def __init__(self, *a, **k):
            calls.append("pickle.Unpickler")
            super().__init__(*a, **k)
    pickle.Unpickler = Unpickler
    from mrdamper.cli import main
    rc = main(sys.argv[1:])
    seen = [m for m in ("torch", "stable_baselines3", "sb3_contrib", "cloudpickle") if m in sys.modules]
    print("PROBE " + json.dumps({"rc": rc, "pickle": calls, "jit_cache": jit_cache, "imported": seen}))
    """
)


def _probe(argv: list[str], cwd: Path) -> dict:
    """Run ``mrdamper ARGV`` in a fresh process that records every pickle load and the pickle-based loaders
    (torch, Stable-Baselines3) imported."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, cwd=cwd, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("PROBE ")][-1]
    return {**json.loads(line[6:]), "stdout": proc.stdout}


EVALUATE = ["evaluate", "--plants", "hammerstein", "--references", "reachable", "--excitations", "road"]
EVALUATE += ["--seeds", "1", "--duration", "0.15", "--settle", "0.1", "--no-plots", "--quiet", "--jobs", "1"]


def test_evaluate_with_its_defaults_loads_no_pickle(tmp_path):
    """The default set (every shipped agent among it) evaluates without unpickling anything or importing torch
    or SB3 (the next test is its control: the probe sees both)."""
    from agents.shipped import shipped_agents
    from mrdamper.scenarios import default_policies

    found = _probe([*EVALUATE, "--out", str(tmp_path / "default")], tmp_path)
    assert found["rc"] == 0 and found["pickle"] == [] and found["imported"] == []
    in_default = [name for name in shipped_agents() if name in default_policies()]  # (some opt out: default_set)
    assert in_default and all(f"\n{name} " in found["stdout"] for name in in_default)  # they ran


def test_the_pickle_probe_sees_a_trusted_load(tmp_path):
    """The control of the test above: an agent folder without actor.npz, loaded with --trust-pickle."""
    bare = tmp_path / "bare"
    shutil.copytree(TRAINED / "v0" / "dagger", bare)
    (bare / ACTOR_FILE).unlink()
    control = _probe([*EVALUATE, "--policies", "pid", "--agent", f"d={bare}", "--trust-pickle", "--env-version", "0"],
                     tmp_path)  # fmt: skip
    assert "pickle.load" in control["pickle"] and {"torch", "stable_baselines3"} <= set(control["imported"])


# ---- npz files ---------------------------------------------------------------------------------------------
def test_npz_object_arrays_are_refused_and_never_unpickled(tmp_path):
    marker = tmp_path / "pwned-npz"
    arrays = read_npz(TRAINED / "v0" / "dagger" / ACTOR_FILE)
    arrays["kinds"] = np.array([Touch(marker)], dtype=object)
    folder = tmp_path / "agent"
    shutil.copytree(TRAINED / "v0" / "dagger", folder)
    np.savez(folder / ACTOR_FILE, **arrays)
    with pytest.raises(ValueError, match=r"array 'kinds.npy' holds Python objects .*refused"):
        AgentPolicy.load(folder, gym.make(ENV_ID, duration=0.005))
    data = tmp_path / "data.npz"
    np.savez(data, t=np.array([Touch(marker)], dtype=object))
    with pytest.raises(DataFormatError, match=r"data.npz: .*array 't.npy' holds Python objects"):
        read_dataset(data)
    assert not marker.exists()
    with np.load(data, allow_pickle=True) as z:  # control: the array is the payload
        z["t"]
    assert marker.exists()


def _npy_member(shape: tuple[int, ...], payload: bytes) -> bytes:
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue() + payload


def _peak_bytes(fn) -> int:
    tracemalloc.start()
    try:
        fn()
    except ValueError:
        pass
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def test_an_npz_whose_header_declares_an_absurd_size_is_refused_without_allocating(tmp_path):
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("t.npy", _npy_member((10**11,), b"\0" * 80))  # 800 GB declared, 80 bytes held
    with pytest.raises(
        DataFormatError, match=r"declares shape \(100000000000,\) of float64 .* holds 80 bytes: refused"
    ):
        read_dataset(path)
    assert _peak_bytes(lambda: read_dataset(path)) < 10e6
    actor = tmp_path / "agent"
    shutil.copytree(TRAINED / "v0" / "dagger", actor)
    with zipfile.ZipFile(actor / ACTOR_FILE, "a") as z:
        z.writestr("w9.npy", _npy_member((10**6, 10**6), b""))
    with pytest.raises(ValueError, match=r"actor.npz is not an actor file .*declares shape \(1000000, 1000000\)"):
        AgentPolicy.load(actor, gym.make(ENV_ID, duration=0.005))


def test_an_npz_over_the_size_limit_is_refused_until_the_limit_is_raised(tmp_path, monkeypatch):
    from mr_env.identification.data import DamperTest
    from mr_env.identification.dataset_format import write_dataset

    n = 1000
    t = np.arange(n) * 1e-4
    path = write_dataset([DamperTest("a", t, np.ones(n), np.zeros(n), np.zeros(n), np.zeros(n))], tmp_path / "d.npz")
    monkeypatch.setenv(MAX_NPZ_BYTES_ENV, "20000")
    with pytest.raises(DataFormatError, match=rf"more than 20000 bytes.*refused; .*set {MAX_NPZ_BYTES_ENV}"):
        read_dataset(path)
    monkeypatch.setenv(MAX_NPZ_BYTES_ENV, "1e6")
    assert len(read_dataset(path)[0]) == n
    monkeypatch.setenv(MAX_NPZ_BYTES_ENV, "lots")
    with pytest.raises(DataFormatError, match=rf"{MAX_NPZ_BYTES_ENV} must be a positive number of bytes"):
        read_dataset(path)


# ---- model and data files ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("hidden", "message"),
    [
        ([10**9], r"layers\[0\].W has shape \(10, 3\), expected \(1000000000, 3\)"),
        ([10**6, 10**6], r"layers must list 2 hidden layers"),
        ([1e300], r"hidden must be a non-empty list of positive integers"),
    ],
)
def test_a_model_file_declaring_absurd_sizes_is_refused_without_allocating(tmp_path, hidden, message):
    from mr_env.plants.model_file import MODELS_DIR

    d = json.loads((MODELS_DIR / "forward-elman.json").read_text())
    d["hidden"] = hidden
    path = tmp_path / "m.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=rf"model file {re.escape(str(path))}: {message}"):
        load_model(path)
    assert _peak_bytes(lambda: load_model(path)) < 10e6


@pytest.mark.parametrize(("cell", "shown"), [("nan", "nan"), ("1e999", "inf"), ("-inf", "-inf")])
def test_a_data_file_with_a_nan_or_enormous_value_names_its_line_and_column(tmp_path, cell, shown):
    rows = [f"{k * 1e-4:.4f},1.0,0.0,0.0,{cell if k == 3 else '5.0'}" for k in range(6)]
    path = tmp_path / "d.csv"
    path.write_text("# units: t=s current=A x=m v=m/s force=N\nt,current,x,v,force\n" + "\n".join(rows) + "\n")
    with pytest.raises(DataFormatError, match=rf"d.csv:6: column 'force'.*value {shown} is not a finite number"):
        read_dataset(path)
    npz = tmp_path / "d.npz"
    n = 5
    t, force = np.arange(n) * 1e-4, np.full(n, math.nan)
    np.savez(
        npz, format=np.array(NPZ_FORMAT), units=np.array(UNITS_SI_STRING),
        names=np.array(["a"]), meta=np.array(["{}"]), offsets=np.array([0, n]), t=t, current=np.ones(n),
        x=np.zeros(n), v=np.zeros(n), force=force,
    )  # fmt: skip
    with pytest.raises(DataFormatError, match=r"d.npz: test 'a', sample 0, column 'force': value nan is not a finite"):
        read_dataset(npz)


# ---- credentials -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "masked"),
    [
        ("postgresql://user:s3cret@host/db", "postgresql://user:***@host/db"),
        (
            "--storage postgresql+psycopg://u:p%40ss/w@h:5432/db --x",
            "--storage postgresql+psycopg://u:***@h:5432/db --x",
        ),
        ("'mysql://root:a:b@c@db.example/x'", "'mysql://root:***@db.example/x'"),
        ("host=h dbname=d user=u password=s3cret port=5", "host=h dbname=d user=u password=*** port=5"),
        ("sqlite:///runs/x.db and postgresql://host/db", "sqlite:///runs/x.db and postgresql://host/db"),
        ("https://user@host/x", "https://user@host/x"),
    ],
)
def test_mask_credentials(text, masked):
    assert mask_credentials(text) == masked


def test_sweep_storage_from_the_environment_is_never_printed(tmp_path, monkeypatch, capsys):
    pytest.importorskip("optuna")
    pytest.importorskip("psycopg")
    from mrdamper.cli import build_parser

    url = "postgresql://sweeper:s3cret-pw@127.0.0.1:1/mrdamper"
    monkeypatch.setenv("MRDAMPER_STORAGE", url)
    assert build_parser("sweep").parse_args(["sweep", "--algo", "ppo"]).storage == url
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    help_text = capsys.readouterr().out
    assert "MRDAMPER_STORAGE" in help_text and "s3cret" not in help_text
    argv = ["sweep", "--algo", "ppo", "--trials", "1", "--timesteps", "64", "--out", str(tmp_path), "--no-progress"]
    with pytest.raises(SystemExit) as info:
        main(argv)  # nothing listens on port 1: the connection fails
    out = capsys.readouterr()
    message = str(info.value.code)
    assert "OperationalError" in message and "s3cret" not in message + out.out + out.err
    assert not list(tmp_path.rglob("agent.json"))


def test_provenance_masks_a_password_on_the_command_line():
    from mr_env.results import provenance

    assert provenance("mrdamper sweep --storage postgresql://u:pw@h/db")["command"] == (
        "mrdamper sweep --storage postgresql://u:***@h/db"
    )
