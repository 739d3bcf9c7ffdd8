"""Elman RNN: stepping vs simulation, RTRL Jacobian vs finite differences, model files and their checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mr_env.plants.elman_net import ElmanNet, Normalization
from mr_env.plants.hammerstein import HammersteinModel
from mr_env.plants.linear_block import LinearBlock
from mr_env.plants.model_file import load_model, shipped_models
from mr_env.plants.rnn import (
    FORWARD_INPUTS,
    FORWARD_OUTPUT,
    INVERSE_INPUTS,
    INVERSE_OUTPUT,
    RNNModel,
)


def _model(hidden: tuple[int, ...] = (10,), seed: int = 0, kind: str = "forward") -> RNNModel:
    rng = np.random.default_rng(seed)
    net = ElmanNet(3, hidden)
    theta = net.init_params(rng, recurrent_scale=0.8)
    if kind == "forward":
        norm = Normalization((0.0, -0.02, -0.5), (1.0, 0.02, 0.5), -2000.0, 2000.0)
        io = (FORWARD_INPUTS, FORWARD_OUTPUT)
    else:
        norm = Normalization((-2000.0, -0.02, -0.5), (2000.0, 0.02, 0.5), 0.0, 1.0)
        io = (INVERSE_INPUTS, INVERSE_OUTPUT)
    linear = {"gain": 579800.0, "a0": 579900.0, "a1": 671.5} if kind == "forward" else None
    return RNNModel(kind, hidden, theta, norm, 1e-4, *io, metadata={"seed": seed}, linear_block=linear)


def _inputs(T: int, n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None] * 1e-3
    f = rng.uniform(1, 5, n)
    return np.stack(np.broadcast_arrays(rng.uniform(0, 1, (T, n)), 0.02 * np.sin(f * t), 0.3 * np.cos(f * t)), -1)


@pytest.mark.parametrize("hidden", [(10,), (10, 10)])
def test_step_matches_simulate(hidden: tuple[int, ...]) -> None:
    model = _model(hidden)
    x = _inputs(50, 4)
    y_sim = model.simulate(x)
    model.reset(4)
    y_step = np.stack([model.step(x[t]).copy() for t in range(50)])
    np.testing.assert_allclose(y_step, y_sim, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(model.simulate(x[:, 2]), y_sim[:, 2], rtol=1e-12, atol=1e-9)  # (T, k) form
    assert y_sim.shape == (50, 4)


def _fd_jacobian(f, theta: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for p in range(theta.size):
        d = np.zeros_like(theta)
        d[p] = eps
        cols.append((f(theta + d) - f(theta - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("hidden", [(4,), (3, 4)], ids=["forward-1-layer", "inverse-2-layer"])
@pytest.mark.parametrize("through_linear", [False, True], ids=["net", "net+G"])
def test_rtrl_jacobian_matches_finite_differences(hidden: tuple[int, ...], through_linear: bool) -> None:
    rng = np.random.default_rng(3)
    net = ElmanNet(3, hidden)
    theta = net.init_params(rng, recurrent_scale=0.9)
    xn = rng.uniform(-1, 1, (25, 3, 3))
    block = LinearBlock(1e-3)  # 1 ms so G's dynamics act within the short sequence
    linear = (block.Ad, block.Bd, block.params.gain) if through_linear else None
    keep = np.arange(2, 25, 3)

    def out(th: np.ndarray) -> np.ndarray:
        y = 3.0 * net.outputs(th, xn) + 0.5
        return (block.simulate(y) if through_linear else y)[keep]

    y, jac = net.jacobian(theta, xn, keep, out_scale=3.0, out_offset=0.5, linear=linear)
    np.testing.assert_allclose(y, out(theta), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jac, _fd_jacobian(out, theta), rtol=1e-6, atol=1e-7)
    assert jac.shape == (keep.size, 3, net.n_params)


def test_jacobian_through_block_equals_filtered_network_jacobian() -> None:
    """The block is linear: filtering the network Jacobian's columns with LinearBlock.simulate gives the same."""
    rng = np.random.default_rng(4)
    net = ElmanNet(3, (5,))
    theta = net.init_params(rng)
    xn = rng.uniform(-1, 1, (40, 2, 3))
    block = LinearBlock(1e-4)
    _, j_net = net.jacobian(theta, xn, out_scale=2.0)
    _, j_lin = net.jacobian(theta, xn, out_scale=2.0, linear=(block.Ad, block.Bd, block.params.gain))
    np.testing.assert_allclose(j_lin, block.simulate(j_net), rtol=1e-10, atol=1e-14)


def test_pack_unpack_and_layout() -> None:
    net = ElmanNet(3, (10, 10))
    assert net.n_params == (30 + 100 + 10) + (100 + 100 + 10) + 11
    theta = np.arange(net.n_params, dtype=float)
    layers, wo, bo = net.unpack(theta)
    np.testing.assert_array_equal(net.pack(layers, wo, bo), theta)
    with pytest.raises(ValueError, match="shape"):
        net.unpack(theta[:-1])
    assert ElmanNet(3, (10,)).n_params == 151


def test_save_load_round_trip(tmp_path: Path) -> None:
    for hidden, kind in (((10,), "forward"), ((10, 10), "inverse")):
        model = _model(hidden, kind=kind)
        path = model.save(tmp_path / f"{kind}.json")
        loaded = load_model(path, ts=1e-4)
        np.testing.assert_array_equal(loaded.theta, model.theta)
        assert loaded.normalization == model.normalization
        assert (loaded.kind, loaded.hidden, loaded.ts, loaded.inputs, loaded.output) == (
            model.kind, model.hidden, model.ts, model.inputs, model.output)  # fmt: skip
        assert loaded.metadata == {"seed": 0}
        x = _inputs(30, 2)
        np.testing.assert_array_equal(loaded.simulate(x), model.simulate(x))
    with pytest.raises(ValueError, match=r"\.json"):
        model.save(tmp_path / "model.npz")


@pytest.fixture
def model_file(tmp_path: Path) -> tuple[Path, dict]:
    path = _model((10, 10), kind="inverse").save(tmp_path / "m.json")
    return path, json.loads(path.read_text())


def _write(path: Path, d: dict) -> Path:
    path.write_text(json.dumps(d))
    return path


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("layers"), "missing field 'layers'"),
        (lambda d: d["normalization"].pop("output_max"), "missing field 'normalization.output_max'"),
        (lambda d: d["layers"][1].pop("U"), r"missing field 'layers\[1\].U'"),
        (lambda d: d["layers"][0].__setitem__("W", [[0.0] * 3] * 9), r"layers\[0\].W has shape \(9, 3\)"),
        (lambda d: d["output_layer"].__setitem__("w", [0.0] * 4), r"output_layer.w has shape \(4,\)"),
        (lambda d: d["layers"][0]["b"].__setitem__(0, float("nan")), "NaN"),
        (lambda d: d.__setitem__("format_version", 99), "unknown format_version 99"),
        (
            lambda d: d.__setitem__("format", "keras"),
            "unknown format .keras.; this version reads mrdamper-gated, mrdamper-gated-inverse, mrdamper-rnn",
        ),
        (lambda d: d.__setitem__("hidden", [10]), "layers must list 1 hidden layers"),
        (lambda d: d.__setitem__("ts", -1), "ts must be a positive"),
        (lambda d: d["normalization"].__setitem__("input_max", [1.0, 1.0]), "input_max has shape"),
    ],
)
def test_load_model_rejects_bad_files(model_file: tuple[Path, dict], edit, message: str) -> None:
    path, d = model_file
    edit(d)
    _write(path, d)  # json writes a NaN literally; the loader must reject it
    with pytest.raises(ValueError, match=message) as info:
        load_model(path)
    assert str(path) in str(info.value)


def test_load_model_ts_mismatch_and_corrupt(model_file: tuple[Path, dict], tmp_path: Path) -> None:
    path, _ = model_file
    with pytest.raises(ValueError, match=r"identified at ts = 0.0001 s but ts = 0.001 s"):
        load_model(path, ts=1e-3)
    assert load_model(path, ts=1e-4).ts == 1e-4
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text(path.read_text()[:200])
    with pytest.raises(ValueError, match="not valid JSON") as info:
        load_model(corrupt)
    assert str(corrupt) in str(info.value)
    with pytest.raises(ValueError, match="cannot be read"):
        load_model(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="no shipped model named 'nonexistent'"):
        load_model("nonexistent")
    with pytest.raises(ValueError, match="not a JSON object"):
        load_model(_write(tmp_path / "list.json", [1, 2]))  # type: ignore[arg-type]


def test_step_shape_checks() -> None:
    model = _model()
    model.reset(3)
    with pytest.raises(ValueError, match="shape"):
        model.step(np.zeros((2, 3)))
    model.reset(1)
    assert model.step(np.array([0.5, 0.0, 0.1])).shape == (1,)
    with pytest.raises(ValueError, match="batch size"):
        model.reset(0)


def test_hammerstein_is_rnn_then_linear_block() -> None:
    model = _model()
    ham = HammersteinModel(model)
    x = _inputs(200, 1)[:, 0]
    f = ham.simulate(x[:, 0], x[:, 1], x[:, 2])
    w = model.simulate(x)
    np.testing.assert_allclose(f, LinearBlock(1e-4).simulate(w))
    assert f.shape == (200,)


@pytest.mark.parametrize("name", ["forward", "inverse", "forward-utfsm", "forward-elman", "inverse-elman"])
def test_shipped_models_load(name: str) -> None:
    if name not in shipped_models():
        pytest.skip(f"shipped model {name!r} not present yet")
    model = load_model(name)
    assert model.kind == name.split("-")[0]
    if name.endswith("elman"):  # the paper's networks
        assert model.hidden == ((10,) if model.kind == "forward" else (10, 10))
    else:  # the gated hysteretic RNN (and its inverse): 16 hysteresis units
        assert model.hidden == (16,)
    assert "training" in model.metadata and "validation" in model.metadata
