"""Damper test data: file formats, readers' errors, resampling, splitting, generation and Figs. 2-5."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mr_env.identification.data import DamperTest, DataFormatError, resample, split_train_validation
from mr_env.identification.dataset_format import read_dataset, write_dataset
from mr_env.identification.utfsm import UTFSM_DIR, read_utfsm

UTFSM = UTFSM_DIR
HEADER = "# units: t=s current=A x=m v=m/s force=N\ntest_id,t,current,x,v,force\n"


def _test(name="a", n=50, ts=1e-3, f=2.0, current=0.5, meta=None) -> DamperTest:
    t = ts * np.arange(n)
    x = 0.01 * np.sin(2 * np.pi * f * t)
    v = 0.01 * 2 * np.pi * f * np.cos(2 * np.pi * f * t)
    cur = np.full(n, current) if np.ndim(current) == 0 else current
    return DamperTest(name, t, cur, x, v, 1e4 * v + 3.0, meta=dict(meta or {"kind": "constant"}))


def _write(tmp_path, text, name="d.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ------------------------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip(tmp_path, suffix):
    tests = [_test("a", meta={"frequency": 2.0, "kind": "constant", "arr": np.arange(2)}), _test("b%2", n=30)]
    path = write_dataset(tests, tmp_path / f"set{suffix}")
    back = read_dataset(path)
    assert [t.name for t in back] == ["a", "b%2"]
    for a, b in zip(tests, back, strict=True):
        for col in ("t", "current", "x", "v", "force"):
            if suffix == ".npz":
                np.testing.assert_array_equal(getattr(a, col), getattr(b, col))
            else:
                np.testing.assert_allclose(getattr(a, col), getattr(b, col), rtol=1e-9, atol=1e-15)
        assert b.meta["file"] == str(path)
    assert back[0].meta["frequency"] == 2.0 and back[0].meta["arr"] == [0, 1]


def test_csv_single_test_without_test_id_and_free_metadata(tmp_path):
    text = (
        "# a plain comment line\n# units: t=s current=A x=m v=m/s force=N\n# operator: rig 7\n"
        "t,current,x,v,force,temperature\n0,0,0,0.1,5,20\n0.001,0,1e-4,0.1,6,20\n"
    )
    (t,) = read_dataset(_write(tmp_path, text, "one_test.csv"))
    assert t.name == "one_test" and len(t) == 2 and t.meta["operator"] == "rig 7"  # extra column ignored
    np.testing.assert_allclose(t.force, [5, 6])


def test_csv_multi_test_groups_rows(tmp_path):
    text = HEADER + "p,0,0,0,0,1\nq , 0, 1,0,0,2\np,1,0,0,0,3\nq,1,1,0,0, 4\n"  # spaces are allowed
    p, q = read_dataset(_write(tmp_path, text))
    assert (p.name, q.name) == ("p", "q")
    np.testing.assert_array_equal(p.force, [1, 3])
    np.testing.assert_array_equal(q.force, [2, 4])


def test_explicit_unit_conversion(tmp_path):
    text = "# units: t=ms current=mA x=mm v=mm/s force=kN\nt,current,x,v,force\n0,500,1,10,1.5\n1,500,2,10,1.6\n"
    (t,) = read_dataset(_write(tmp_path, text))
    np.testing.assert_allclose(t.t, [0, 1e-3])
    np.testing.assert_allclose(t.current, [0.5, 0.5])
    np.testing.assert_allclose(t.x, [1e-3, 2e-3])
    np.testing.assert_allclose(t.v, [0.01, 0.01])
    np.testing.assert_allclose(t.force, [1500, 1600])
    assert t.meta["units_converted"] == {"t": "ms", "current": "mA", "x": "mm", "v": "mm/s", "force": "kN"}


def test_write_rejects_bad_names_and_suffix(tmp_path):
    with pytest.raises(ValueError, match="duplicate"):
        write_dataset([_test("a"), _test("a")], tmp_path / "x.csv")
    with pytest.raises(ValueError, match="comma"):
        write_dataset([_test("a,b")], tmp_path / "x.csv")
    with pytest.raises(ValueError, match=r"\.csv or \.npz"):
        write_dataset([_test("a")], tmp_path / "x.txt")
    with pytest.raises(ValueError, match="no tests"):
        write_dataset([], tmp_path / "x.csv")


def test_read_directory(tmp_path):
    write_dataset([_test("a")], tmp_path / "1.csv")
    write_dataset([_test("b")], tmp_path / "2.npz")
    assert [t.name for t in read_dataset(tmp_path)] == ["a", "b"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataFormatError, match="no .csv or .npz"):
        read_dataset(empty)


# ------------------------------------------------------------------------------------------ error paths

CSV_ERRORS = [
    # (file text, pattern the message must match: file:line and the column)
    (HEADER.replace(",force", "") + "a,0,0,0,0\n", r"d\.csv:2: missing column\(s\) \['force'\]"),
    (HEADER + "a,0,0,0,0,1\na,0.002,0,0,0,1\na,0.001,0,0,0,1\n", r"d\.csv:5: column 't': time must increase"),
    (HEADER + "a,0,0,0,0,1\na,0,0,0,0,1\n", r"d\.csv:4: column 't': time must increase"),
    (HEADER + "a,0,0,0,0,1\na,1,0,nan,0,1\n", r"d\.csv:4: column 'x': value nan is not a finite"),
    (HEADER + "a,0,0,0,0,inf\n", r"d\.csv:3: column 'force': value inf"),
    (HEADER + "a,0,0,0,0,1\na,1,0.5A,0,0,1\n", r"d\.csv:4: column 'current': cannot parse '0\.5A'"),
    (HEADER + "a,0,0,0,,1\n", r"d\.csv:3: column 'v': cannot parse ''"),
    (HEADER + "a,0,0,0,0,1,7\n", r"d\.csv:3: expected 6 comma-separated fields"),
    (
        HEADER.replace("force=N", "force=lbf") + "a,0,0,0,0,1\n",
        r"d\.csv:1: column 'force' has unit 'lbf'; supported: N, kN",
    ),
    (HEADER.replace(" force=N", "") + "a,0,0,0,0,1\n", r"d\.csv:1: units line gives no unit for column 'force'"),
    (HEADER.replace("x=m", "x:m") + "a,0,0,0,0,1\n", r"d\.csv:1: units entry 'x:m'"),
    ("test_id,t,current,x,v,force\na,0,0,0,0,1\n", r"d\.csv: missing '# units:' line"),
    ("# units: t=s current=A x=m v=m/s force=N\n", r"d\.csv: no header line"),
    (HEADER, r"d\.csv: no data rows"),
    ("# test: {not json}\n" + HEADER + "a,0,0,0,0,1\n", r"d\.csv:1: '# test:' metadata is not valid JSON"),
    ('# test: {"nom": 1}\n' + HEADER + "a,0,0,0,0,1\n", r"d\.csv:1: '# test:' metadata must be a JSON object"),
    (HEADER.replace("force\n", "force,x\n") + "a,0,0,0,0,1,2\n", r"d\.csv:2: duplicate column"),
]


@pytest.mark.parametrize(("text", "pattern"), CSV_ERRORS)
def test_csv_errors_name_file_line_and_column(tmp_path, text, pattern):
    with pytest.raises(DataFormatError, match=pattern):
        read_dataset(_write(tmp_path, text))


def _npz(tmp_path, **change) -> Path:
    path = write_dataset([_test("a"), _test("b")], tmp_path / "s.npz")
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    arrays.update(change)
    for k in [k for k, v in change.items() if v is None]:
        del arrays[k]
    np.savez(path, **arrays)
    return path


def test_npz_errors(tmp_path):
    t = np.concatenate([_test("a").t, _test("b").t])
    bad_t = t.copy()
    bad_t[55] = bad_t[54]
    cases = [
        ({"force": None}, r"s\.npz: missing array\(s\) \['force'\]"),
        ({"x": np.where(np.arange(100) == 60, np.nan, 0.0)}, r"s\.npz: test 'b', sample 10, column 'x': value nan"),
        ({"t": bad_t}, r"s\.npz: test 'b', sample 5, column 't': time must increase"),
        ({"offsets": np.array([0, 40, 90])}, r"s\.npz: 'offsets' must run from 0 to 100"),
        ({"units": np.array("t=s current=A x=m v=m/s force=lbf")}, r"s\.npz: array 'units': column 'force' has unit"),
        ({"format": np.array("something else")}, r"s\.npz: format 'something else'"),
        ({"meta": np.array(["{}", "{oops"])}, r"s\.npz: test 'b': metadata is not valid JSON"),
    ]
    for change, pattern in cases:
        with pytest.raises(DataFormatError, match=pattern):
            read_dataset(_npz(tmp_path, **change))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DataFormatError, match=r"junk\.npz: not a readable"):
        read_dataset(tmp_path / "junk.npz")


def test_read_dataset_unknown_or_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        read_dataset(tmp_path / "nope.csv")
    with pytest.raises(DataFormatError, match="unknown data set format"):
        read_dataset(_write(tmp_path, "x", "d.txt"))


def test_damper_test_validates_shapes():
    with pytest.raises(ValueError, match="one length"):
        DamperTest("bad", np.arange(3.0), np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3))
    t = DamperTest("ok", [0, 1], [0, 0], [0, 0], [0, 0], [1, 2])
    assert t.force.dtype == float and t.ts == 1.0 and t.duration == 1.0 and len(t) == 2


# ------------------------------------------------------------------------------------------ measured data


def _utfsm_file(tmp_path, name="25mm0x25Hz0x75A.txt", rows=None) -> Path:
    rows = rows or ["0.000 1.0 10.0 5.0", "0.005 1.05 10.0 6.0", "0.010 1.1 10.0 7.0"]
    p = tmp_path / name
    p.write_text("\n".join(rows) + "\n")
    return p


def test_read_utfsm_file_converts_to_si(tmp_path):
    (t,) = read_utfsm(_utfsm_file(tmp_path))
    assert t.name == "25mm0x25Hz0x75A"
    assert t.meta["amplitude"] == pytest.approx(0.025) and t.meta["frequency"] == 0.25
    assert t.meta["nominal_current"] == 0.75 and t.meta["kind"] == "measured"
    np.testing.assert_allclose(t.x, [1e-3, 1.05e-3, 1.1e-3])
    np.testing.assert_allclose(t.v, [0.01] * 3)
    np.testing.assert_allclose(t.current, [0.75] * 3)
    np.testing.assert_allclose(t.force, [5, 6, 7])


def test_read_utfsm_errors(tmp_path):
    with pytest.raises(DataFormatError, match="file name is not of the form"):
        read_utfsm(_utfsm_file(tmp_path, "test.txt"))
    with pytest.raises(DataFormatError, match=r"2mm5Hz1A\.txt:2: expected 4 columns"):
        read_utfsm(_utfsm_file(tmp_path, "2mm5Hz1A.txt", ["0 1 2 3", "0.005 1 2"]))
    with pytest.raises(DataFormatError, match=r"2mm5Hz1A\.txt:2: column 4 \(force\): cannot parse 'x'"):
        read_utfsm(_utfsm_file(tmp_path, "2mm5Hz1A.txt", ["0 1 2 3", "0.005 1 2 x"]))
    with pytest.raises(DataFormatError, match=r"2mm5Hz1A\.txt:3: column 't': time must increase"):
        read_utfsm(_utfsm_file(tmp_path, "2mm5Hz1A.txt", ["0 1 2 3", "0.005 1 2 3", "0.005 1 2 3"]))
    with pytest.raises(DataFormatError, match=r"2mm5Hz1A\.txt:1: column 'x': value nan"):
        read_utfsm(_utfsm_file(tmp_path, "2mm5Hz1A.txt", ["0 nan 2 3", "0.005 1 2 3"]))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataFormatError, match="no files named like"):
        read_utfsm(empty)


def test_shipped_measured_tests_are_the_originals_with_their_licence():
    """The 30 measured tests ship gzip-compressed, byte for byte the originals (SHA256SUMS), with the MIT
    licence and a README naming the source."""
    import gzip
    import hashlib

    sums = dict(line.split()[::-1] for line in (UTFSM / "SHA256SUMS").read_text().splitlines())
    assert len(sums) == 30
    for name, digest in sums.items():
        assert hashlib.sha256(gzip.decompress((UTFSM / f"{name}.gz").read_bytes())).hexdigest() == digest, name
    assert "MIT License" in (UTFSM / "LICENSE").read_text()
    assert "DanielMaurelE/vRTHS_AMBC_MRdamper" in (UTFSM / "README.md").read_text()


def test_read_utfsm_shipped_data():
    tests = read_utfsm()
    assert read_utfsm(UTFSM)[0].name == tests[0].name == "2mm5Hz0A"
    assert len(tests) == 30
    assert {t.meta["nominal_current"] for t in tests} == {0.0, 0.25, 0.5, 0.75, 1.0}
    peak_v = max(np.abs(t.v).max() for t in tests)
    assert 0.08 < peak_v < 0.09  # README: up to about 0.087 m/s (mm/s converted)
    assert max(np.abs(t.x).max() for t in tests) < 0.026
    assert all(t.ts in (pytest.approx(1e-3), pytest.approx(5e-3)) for t in tests)


# ------------------------------------------------------------------------------------------ resampling


def test_resample_down_is_anti_aliased():
    ts = 1e-4
    t = ts * np.arange(20000)
    clean = np.sin(2 * np.pi * 2.0 * t)
    alias = 0.5 * np.sin(2 * np.pi * 950.0 * t)  # above the new Nyquist (500 Hz): must be removed
    cur = np.where(t > 1.0, 1.0, 0.2)
    test = DamperTest("s", t, cur, 0.01 * clean, clean, 100 * (clean + alias))
    out = resample(test, 1e-3)
    assert out.ts == pytest.approx(1e-3) and len(out) == 2000 and out.t[-1] <= t[-1]
    inner = slice(20, -20)  # away from the edges
    np.testing.assert_allclose(out.force[inner], 100 * np.sin(2 * np.pi * 2.0 * out.t[inner]), atol=1.0)
    np.testing.assert_allclose(out.x[inner], 0.01 * np.sin(2 * np.pi * 2.0 * out.t[inner]), atol=1e-5)
    assert set(np.unique(out.current)) == {0.2, 1.0}  # held command, never filtered
    assert out.meta["resampled_from_ts"] == pytest.approx(ts)


def test_resample_up_and_identity_and_errors():
    test = _test(n=200, ts=5e-3, f=1.0)
    up = resample(test, 1e-3)
    assert len(up) == 996 and up.ts == pytest.approx(1e-3)
    np.testing.assert_allclose(up.x, 0.01 * np.sin(2 * np.pi * up.t), atol=1e-6)
    assert up.meta["resample_method"] == "cubic spline"
    same = resample(test, 5e-3)
    np.testing.assert_array_equal(same.force, test.force)
    assert same.force is not test.force
    with pytest.raises(ValueError, match="not uniformly"):
        resample(DamperTest("n", [0, 1, 3], [0] * 3, [0] * 3, [0] * 3, [0] * 3), 0.5)
    with pytest.raises(ValueError, match="simple fraction"):
        resample(test, 5e-3 * math.pi)
    with pytest.raises(ValueError, match="positive"):
        resample(test, -1.0)


# ------------------------------------------------------------------------------------------ splitting


def test_split_by_test_interleaves_and_never_leaks():
    tests = [_test(f"v{v}_i{i}", current=i / 10) for v in range(4) for i in range(11)]
    train, val = split_train_validation(tests)
    assert len(train) + len(val) == 44 and len(val) == 13
    assert not {t.name for t in train} & {t.name for t in val}
    assert {t.meta["split"] for t in train} == {"train"} and {t.meta["split"] for t in val} == {"validation"}
    val_names = [t.name for t in val]
    assert val_names[:3] == ["v0_i3", "v0_i6", "v0_i9"]  # spread over the currents
    assert {n.split("_")[0] for n in val_names} == {"v0", "v1", "v2", "v3"}  # every velocity in both
    for seed in (1, 2):
        tr, va = split_train_validation(tests, seed=seed)
        assert len(va) == 13 and not {t.name for t in tr} & {t.name for t in va}
    assert [t.name for t in split_train_validation(tests, seed=1)[1]] != val_names
    assert "split" not in tests[0].meta  # inputs untouched


def test_split_by_time_is_chronological():
    tests = [_test("a", n=100), _test("b", n=10)]
    train, val = split_train_validation(tests, fraction=0.7, by="time")
    assert [len(t) for t in train] == [70, 7] and [len(t) for t in val] == [30, 3]
    for tr, va, orig in zip(train, val, tests, strict=True):
        assert tr.t[-1] < va.t[0]
        np.testing.assert_array_equal(np.concatenate([tr.force, va.force]), orig.force)
        assert va.meta["split_start"] == len(tr)


def test_split_errors():
    with pytest.raises(ValueError, match="fraction"):
        split_train_validation([_test()], fraction=1.0)
    with pytest.raises(ValueError, match="unique"):
        split_train_validation([_test("a"), _test("a")])
    with pytest.raises(ValueError, match="at least two"):
        split_train_validation([_test("a")])
    with pytest.raises(ValueError, match="too short"):
        split_train_validation([_test("a", n=3)], by="time")
    with pytest.raises(ValueError, match="by must be"):
        split_train_validation([_test("a"), _test("b")], by="current")
    train, val = split_train_validation([_test("a"), _test("b")])
    assert len(train) == 1 and len(val) == 1


# ------------------------------------------------------------------------------------------ generation


def test_paper_protocol_structure():
    from mr_env.identification.generate import paper_protocol

    tests = paper_protocol(ts=1e-3, cycles=0.5, settle_cycles=0.5, velocities=(0.262, 0.524), noise_std=0.0)
    assert len(tests) == 22
    assert tests[0].name == "sine_v0.262_i0" and tests[-1].name == "sine_v0.524_i1"
    t = tests[-1]
    assert t.meta["frequency"] == 4.0 and t.meta["max_velocity"] == 0.524 and t.meta["kind"] == "constant"
    assert len(t) == 125 and t.t[0] == 0.0 and t.meta["settle_time"] == pytest.approx(0.125)
    np.testing.assert_allclose(t.current, 1.0)
    np.testing.assert_allclose(t.x, 0.02085 * np.sin(2 * np.pi * 4.0 * (t.t + 0.125)), atol=1e-12)
    peaks = [np.abs(x.force).max() for x in tests[11:]]
    assert np.all(np.diff(peaks) > 0) and peaks[-1] == pytest.approx(2441, rel=0.02)


def test_generation_is_seeded_and_batch_independent():
    from mr_env.identification.generate import generate_dataset, paper_protocol, varying_current_tests

    kw = dict(ts=1e-3, settle_cycles=0.25, velocities=(0.524,), noise_std=2.0, seed=3)
    both = generate_dataset(
        cycles=0.5, varying_duration=0.6, currents=(0.0, 1.0), high_currents=(), controller_kinds=(), **kw
    )
    const = paper_protocol(cycles=0.5, currents=(0.0, 1.0), **kw)
    varying = varying_current_tests(duration=0.6, **kw)
    assert [t.name for t in both] == [t.name for t in const + varying]
    for a, b in zip(both, const + varying, strict=True):
        np.testing.assert_allclose(a.force, b.force, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(a.current, b.current)
    other = varying_current_tests(duration=0.6, **{**kw, "seed": 4})
    assert not np.array_equal(other[1].current, varying[1].current)  # random profile follows the seed
    np.testing.assert_array_equal(other[0].current, varying[0].current)  # the staircase is fixed
    for t in varying:
        assert t.current.min() >= 0.0 and t.current.max() <= 1.0 and np.ptp(t.current) > 0.1
    assert np.ptp(varying[0].current) == 1.0  # the staircase starts 0 A -> 1 A
    clean = paper_protocol(cycles=0.5, currents=(0.0,), **{**kw, "noise_std": 0.0})[0]
    assert np.std(const[0].force - clean.force) == pytest.approx(2.0, rel=0.3)


def test_generate_cli_writes_data_and_figures(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from mrdamper.cli import main

    out = tmp_path / "ds.csv"
    args = ["generate-data", "-o", str(out), "--ts", "1e-3", "--cycles", "1", "--settle-cycles", "0.5"]
    args += ["--velocities", "0.524,0.262", "--currents", "0,0.5,1", "--varying", "steps", "--varying-duration", "0.5"]
    args += ["--figures", str(tmp_path / "figs"), "--quiet", "--seed", "7", "--controller", "none"]
    args += ["--high-currents", ""]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "8 tests (6 paper, 2 varying)" in text
    tests = read_dataset(out)
    assert len(tests) == 8 and tests[0].meta["seed"] == 7 and tests[0].meta["noise_std"] == 2.0
    figs = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert figs == ["fig4_characteristics_v0.262.png", "fig5_characteristics_v0.524.png"]
    assert json.loads(json.dumps(tests[0].meta))  # metadata stays JSON


def test_controller_tests_cover_what_a_controller_commands():
    """Bang-bang switching at every rate, levels, PRBS, chirps up to 2 A, under sines, road, slow motion,
    bursts that stop, and rest; each test is the same whichever others are generated with it."""
    from mr_env.identification.generate import CONTROLLER_KINDS, controller_tests, generate_dataset

    kw = dict(ts=1e-4, duration=0.2, seed=5)
    tests = controller_tests(motions=("sine0.131", "road0.1", "burst", "rest"), **kw)
    names = {t.name for t in tests}
    assert {"ctl_switch1_sine0.131_top1", "ctl_switch1_sine0.131_top2", "ctl_chirp_road0.1_top2"} <= names
    assert {t.meta["family"] for t in tests} == {"controller"}
    assert {t.name for t in tests if t.meta["motion"] == "rest"} == {
        "ctl_switch100_rest_top1", "ctl_switch100_rest_top2", "ctl_levels_rest_top2"}  # fmt: skip
    by = {t.name: t for t in tests}
    for hold in (1, 10, 100, 1000):
        cur = by[f"ctl_switch{hold}_sine0.131_top2"].current
        assert set(np.unique(cur)) <= {0.0, 2.0}
        changes = np.flatnonzero(np.diff(cur)) + 1
        assert np.all(changes % hold == 0)
    assert by["ctl_levels_road0.1_top2"].current.max() <= 2.0
    assert np.abs(by["ctl_levels_rest_top2"].force).max() < 15.0  # at rest: load-cell noise only
    burst = by["ctl_switch1000_burst_top2"]
    assert np.abs(burst.x).max() <= 0.01 + 1e-12 and np.abs(burst.v).max() > 0.1
    one = controller_tests(kinds=("prbs",), motions=("road0.1",), **kw)[0]
    np.testing.assert_array_equal(one.current, by["ctl_prbs_road0.1_top2"].current)
    np.testing.assert_allclose(one.force, by["ctl_prbs_road0.1_top2"].force, rtol=1e-9, atol=1e-6)
    assert set(CONTROLLER_KINDS) == {t.meta["kind"] for t in tests}
    mixed = generate_dataset(
        ts=1e-3, cycles=0.5, velocities=(0.524,), currents=(0.0,), kinds=(), high_currents=(2.0,),
        controller_kinds=("levels",), controller_motions=("rest",), controller_duration=0.1,
    )  # fmt: skip
    assert [t.meta["family"] for t in mixed] == ["paper", "high-current", "controller"]
    assert mixed[1].current[0] == 2.0


def test_generate_rejects_bad_arguments(tmp_path):
    from mr_env.identification.generate import paper_protocol, varying_current_tests

    with pytest.raises(ValueError, match="unknown varying-current kind"):
        varying_current_tests(kinds=("chirp",))
    with pytest.raises(ValueError, match="noise_std"):
        paper_protocol(noise_std=-1.0, velocities=(0.524,), currents=(0.0,))
    with pytest.raises(ValueError, match="stroke"):
        paper_protocol(amplitude=0.05, velocities=(0.524,), currents=(0.0,))
    from mr_env.identification.generate import controller_tests

    with pytest.raises(ValueError, match="unknown controller-test kind"):
        controller_tests(kinds=("sawtooth",))
    with pytest.raises(ValueError, match="unknown controller-test motion"):
        controller_tests(motions=("moon",), kinds=("prbs",))


def test_plot_characteristics_needs_constant_tests(tmp_path):
    pytest.importorskip("matplotlib")
    from mr_env.identification.figures import plot_characteristics

    with pytest.raises(ValueError, match="no constant-current"):
        plot_characteristics([_test(current=np.linspace(0, 1, 50))], tmp_path)
    (path,) = plot_characteristics([_test("m1", current=0.0), _test("m2", current=1.0)], tmp_path)
    assert path.name == "characteristics_v0.126.png" and path.stat().st_size > 1000


def test_read_utfsm_reads_gzip_like_plain_text(tmp_path):
    import gzip

    plain = _utfsm_file(tmp_path)
    packed = tmp_path / "gz" / "25mm0x25Hz0x75A.txt.gz"
    packed.parent.mkdir()
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    (a,), (b,) = read_utfsm(plain), read_utfsm(packed.parent)
    assert a.name == b.name == "25mm0x25Hz0x75A" and np.array_equal(a.force, b.force) and np.array_equal(a.x, b.x)


def test_identification_loads_the_shipped_tests_by_name(tmp_path, monkeypatch):
    from mr_env.identification.loading import load_tests

    monkeypatch.chdir(tmp_path)  # no file named utfsm here
    tests, what = load_tests("utfsm", ts=0.001)
    assert len(tests) == 30 and "mr_env/data/utfsm-sine-tests (shipped)" in what
    assert all(t.ts == pytest.approx(0.001) for t in tests)
