"""Bad input is refused where it enters, in one line, before anything touches the disk: Minari
dataset ids, sweep spec files, seeds, grid sizes, ``max_cells`` and the rows a sweep resumes from."""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import pytest
import ray

from agents.data.minari_data import check_dataset_id, check_new_dataset, export_minari, import_minari
from agents.ray_runtime import init_ray
from agents.sweeps import sweep
from agents.sweeps.jobs import CONTACT_COLUMNS, JOBS, METRICS, TIMINGS, get_job, run_cell
from agents.sweeps.sweep import (
    MAX_CELLS,
    MAX_ROW_BYTES,
    MAX_SEEDS,
    MAX_SPEC_BYTES,
    SweepSpec,
    _record,
    check_row,
    expand,
    finished_rows,
    run_sweep,
)
from shepherd_cli.main import main

GOOD_IDS = ["shepherd/planner-v0", "ab/c-v12", "a/b/c-v0", "planner-v3", "my_ns/with-dash_name-v1"]
BAD_IDS = [
    "",
    "../../escape-v0",
    "shepherd/../../escape-v0",
    "./x-v0",
    "/tmp/abs-v0",
    "//x-v0",
    "ab//c-v0",
    "ab/c-v0/",
    "bad id with spaces",
    "ab/c-v0\n",
    "ab/\tc-v0",
    "ab/c",  # no version
    "ab/c-v",
    "ab/c-v01",  # Minari would store it as -v1
    "ab/c-vx",
    "ab/c.d-v0",
    "ab/ć-v0",  # ASCII only
    "ab/c-v٣",
    "a/b-v0",  # Minari's namespace has 2 characters or more
    "ab\\c-v0",
    "ab/c-v0;rm",
    "ns/" + "x" * 300 + "-v0",
    None,
    3,
    ["ab/c-v0"],
]


# -- Minari ids -------------------------------------------------------------------------------------
@pytest.fixture()
def store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "store" / "datasets"))
    return tmp_path / "store" / "datasets"


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("dataset_id", GOOD_IDS)
def test_well_formed_minari_ids_pass(store: Path, dataset_id: str) -> None:
    assert check_dataset_id(dataset_id) == dataset_id


@pytest.mark.parametrize("dataset_id", BAD_IDS)
def test_bad_minari_ids_are_refused_by_every_reader_and_writer_before_touching_disk(
    store: Path, tmp_path: Path, dataset_id: Any
) -> None:
    before = _tree(tmp_path)
    for call in (check_dataset_id, check_new_dataset, import_minari, lambda i: export_minari(None, i)):
        with pytest.raises(ValueError, match="bad Minari dataset id") as info:
            call(dataset_id)
        assert "\n" not in str(info.value)
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("dataset_id", ["../../escape-v0", "/ABS/escape-v0", "bad id with spaces", "ab//c-v0"])
def test_cli_refuses_a_bad_minari_id_in_one_line_before_recording(
    store: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], dataset_id: str
) -> None:
    dataset_id = dataset_id.replace("/ABS", str(tmp_path))
    out = tmp_path / "work" / "demos.npz"
    out.parent.mkdir()
    before = _tree(tmp_path)
    assert main(["demos", "--episodes", "1", "--max-steps", "5", "--out", str(out), "--minari", dataset_id]) == 2
    assert _tree(tmp_path) == before  # no demos file, no folder inside or outside the store
    err = capsys.readouterr().err.strip()
    assert "bad Minari dataset id" in err and len(err.splitlines()) == 1
    for command in (["train", "bc"], ["reproduce"]):  # --demos minari:ID, refused the same way
        code = main([*command, "--demos", f"minari:{dataset_id}", "--out", str(tmp_path / "work" / "run")])
        assert code == 2 and "bad Minari dataset id" in capsys.readouterr().err
    assert _tree(tmp_path) == before


def test_a_missing_dataset_and_a_malformed_store_are_one_line(
    store: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "bc")
    assert main(["train", "bc", "--demos", "minari:shepherd/none-v0", "--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert "no local Minari dataset 'shepherd/none-v0'" in err and str(store) in err and len(err.splitlines()) == 1
    (store / "ns" / "bad id" / "data").mkdir(parents=True)  # left by an older version: Minari refuses the store
    assert main(["train", "bc", "--demos", "minari:shepherd/none-v0", "--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds a folder that is no dataset id" in err and len(err.splitlines()) == 1


# -- spec files -------------------------------------------------------------------------------------
GOOD_SPEC = 'job = "simulate"\nseeds = [0]\n[grid]\nn_sheep = [3]\n'


def _dry_run(spec: str | Path, tmp_path: Path, *flags: str) -> int:
    return main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--dry-run", "--no-progress", *flags])


def _one_line(capsys: pytest.CaptureFixture[str], *needles: str) -> None:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err


def _write(path: Path, text: str | bytes) -> Path:
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda d: Path("/dev/zero"), "not a regular file"),
        (lambda d: Path("/dev/null"), "not a regular file"),
        (lambda d: d, "not a regular file"),  # a folder
        (lambda d: (os.mkfifo(d / "fifo"), d / "fifo")[1], "not a regular file"),  # would block forever
        (lambda d: (os.symlink("/dev/zero", d / "link.toml"), d / "link.toml")[1], "not a regular file"),
        (lambda d: _write(d / "big.toml", GOOD_SPEC + "#" * MAX_SPEC_BYTES), f"larger than {MAX_SPEC_BYTES}"),
        (lambda d: _write(d / "bin.toml", b"\xff\xfe\x00"), "not a valid TOML spec"),
        (lambda d: _write(d / "bad.toml", "job = "), "not a valid TOML spec"),
        (lambda d: _write(d / "deep.toml", GOOD_SPEC + "[fixed]\nx = " + "[" * 50_000 + "]" * 50_000), "nested"),
        (lambda d: _write(d / "inl.toml", GOOD_SPEC + "[fixed]\nx = " + "{a=" * 5000 + "1" + "}" * 5000), "nested"),
        (lambda d: _write(d / "dot.toml", GOOD_SPEC + "[fixed]\n" + ".".join(["a"] * 5000) + " = 1"), "nest deeper"),
        (lambda d: _write(d / "list.toml", GOOD_SPEC + "[fixed]\nx = [[1]]"), "values must be"),
    ],
    ids=[
        "dev-zero",
        "dev-null",
        "folder",
        "fifo",
        "link-to-device",
        "too-big",
        "binary",
        "bad-toml",
        "deep-arrays",
        "deep-tables",
        "deep-dotted-keys",
        "nested-list",
    ],
)
def test_bad_spec_files_are_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make: Any, message: str
) -> None:
    assert _dry_run(make(tmp_path), tmp_path) == 2
    _one_line(capsys, message)
    assert not (tmp_path / "out").exists()


def test_missing_spec_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _dry_run(tmp_path / "none.toml", tmp_path) == 2
    _one_line(capsys, "none.toml")


# -- seeds, grid size, max_cells ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "seeds",
    [
        {"first": 0, "count": 10**11},
        {"first": 0, "count": MAX_SEEDS + 1},
        {"first": 0, "count": True},
        {"first": True, "count": 3},
        {"first": 0, "count": 0},
        {"first": -1, "count": 3},
        {"first": 0.0, "count": 3},
        {"first": 0, "count": "3"},
        {"count": 3},
        {"first": 0, "count": 3, "step": 1},
        [True],
        [0, False],
        [-1],
        [1.0],
        ["0"],
        [[0]],
        [],
        [0, 0],
        list(range(MAX_SEEDS + 1)),
        7,
        "0-9",
        None,
    ],
)
def test_bad_seeds_are_refused(seeds: Any) -> None:
    started = time.perf_counter()
    with pytest.raises(ValueError, match="seeds"):
        SweepSpec.from_dict({"job": "simulate", "seeds": seeds, "grid": {"n_sheep": [3]}})
    assert time.perf_counter() - started < 1


def test_good_seeds_are_taken_up_to_the_cell_limit() -> None:
    spec = SweepSpec.from_dict({"job": "simulate", "seeds": {"first": 5, "count": 3}, "grid": {"n_sheep": [3]}})
    assert spec.seeds == (5, 6, 7)
    spec = SweepSpec.from_dict({"job": "simulate", "seeds": {"first": 0, "count": MAX_CELLS}, "grid": {"n_sheep": [3]}})
    assert len(spec.seeds) == MAX_CELLS


@pytest.mark.parametrize(
    "grid, seeds",
    [
        ({"n_sheep": list(range(1, 1001)), "max_steps": list(range(10, 1010))}, [0]),
        ({"n_sheep": list(range(1, 101))}, {"first": 0, "count": MAX_CELLS // 100 + 1}),
        ({f"f{i}": [1, 2] for i in range(40)}, [0]),  # 2**40 points: counted, never expanded
    ],
)
def test_grids_beyond_the_cell_limit_are_refused_before_expanding(grid: dict, seeds: Any) -> None:
    started = time.perf_counter()
    with pytest.raises(ValueError, match=f"more than the {MAX_CELLS}"):
        SweepSpec.from_dict({"job": "simulate", "seeds": seeds, "grid": grid})
    assert time.perf_counter() - started < 2


def test_cli_refuses_a_huge_grid_under_dry_run_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = _write(
        tmp_path / "big.toml",
        f'job = "simulate"\nseeds = [0]\n[grid]\nn_sheep = {list(range(1, 1001))}\nmax_steps = {list(range(10, 1010))}',
    )
    started = time.perf_counter()
    assert _dry_run(spec, tmp_path) == 2
    assert time.perf_counter() - started < 5
    _one_line(capsys, "(cell, seed) pairs")


@pytest.mark.parametrize("max_cells", [0, -1, -100, True, 1.5, "2"])
def test_bad_max_cells_is_refused(tmp_path: Path, max_cells: Any) -> None:
    spec = SweepSpec.from_dict({"job": "simulate", "seeds": [0], "grid": {"n_sheep": [3]}})
    with pytest.raises(ValueError, match="max_cells"):
        run_sweep(spec, tmp_path / "out", max_cells=max_cells, progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["0", "-2"])
def test_cli_refuses_bad_max_cells(tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str) -> None:
    spec = _write(tmp_path / "s.toml", GOOD_SPEC)
    assert _dry_run(spec, tmp_path, "--max-cells", value) == 2
    _one_line(capsys, "--max-cells")


# -- resumed rows --------------------------------------------------------------------------------
TINY = {"job": "simulate", "seeds": [0, 1, 2], "fixed": {"max_steps": 15}, "grid": {"n_sheep": [3]}}


@pytest.fixture(scope="module")
def genuine(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    """The rows ``_record`` writes for ``TINY``'s three (cell, seed) pairs, as read back."""
    spec, out = SweepSpec.from_dict(TINY), tmp_path_factory.mktemp("rows")
    cells = expand(spec)
    for c in cells:
        _record(out, c, spec.job, run_cell(spec.job, c.fields, c.seed))
    return [json.loads((out / "cells" / f"{c.id}.json").read_text()) for c in cells]


def _forge(row: dict[str, Any], change: Any) -> dict[str, Any]:
    row = copy.deepcopy(row)
    change(row)
    return row


def _set(key: str, value: Any) -> Any:
    return lambda r: r.__setitem__(key, value)


def _drop(key: str) -> Any:
    return lambda r: r.pop(key)


def _set_field(key: str, value: Any) -> Any:
    return lambda r: r["fields"].__setitem__(key, value)


FORGERIES = {
    # forged results
    "from scratch": lambda r: r.clear() or r.update(status="ok", mean_steps=999999, n_sheep=777),
    "no fingerprint": lambda r: r.pop("fingerprint"),
    "made-up fingerprint": _set("fingerprint", "0" * 64),
    "an injected column": _set("n_sheep", 777),
    "an unknown key": _set("note", "x"),
    # missing keys
    **{f"no {k}": _drop(k) for k in (*sorted(sweep.ROW_KEYS - {"fingerprint"}), *METRICS, CONTACT_COLUMNS[0])},
    # malformed numbers
    **{
        f"{k} = {v!r}": _set(k, v)
        for k in ("mean_steps", "success_rate", "episodes", CONTACT_COLUMNS[1], TIMINGS[0])
        for v in (math.nan, math.inf, -math.inf, None, "1", True, [1])
    },
    "success_rate 1.5": _set("success_rate", 1.5),
    "success_rate -0.1": _set("success_rate", -0.1),
    "episodes 0": _set("episodes", 0),
    "episodes 1.0": _set("episodes", 1.0),
    # wrong fields, seed, job, status
    "fields n_sheep 4": _set_field("n_sheep", 4),
    "fields n_sheep 3.0": _set_field("n_sheep", 3.0),
    "fields n_sheep true": _set_field("n_sheep", True),
    "fields n_sheep '3'": _set_field("n_sheep", "3"),
    "fields with one more": _set_field("n_dogs", 2),
    "fields with one less": lambda r: r["fields"].pop("max_steps"),
    "fields not a table": _set("fields", [["n_sheep", 3]]),
    "fields nested": _set_field("n_sheep", [[3]]),
    "seed 1": _set("seed", 1),
    "seed -1": _set("seed", -1),
    "seed false": _set("seed", False),
    "seed '0'": _set("seed", "0"),
    "job evaluate": _set("job", "evaluate"),
    "job unknown": _set("job", "nope"),
    "status OK": _set("status", "OK"),
    "status error, no error": _set("status", "error"),
    "status ok with an error": _set("error", "boom"),
    "cell of another name": _set("cell", "0123456789abcdef"),
}


@pytest.mark.parametrize("name", FORGERIES)
def test_forged_or_malformed_rows_are_refused(genuine: list[dict[str, Any]], name: str) -> None:
    row = _forge(genuine[0], FORGERIES[name])
    with pytest.raises(ValueError):
        check_row(row, genuine[0]["cell"])


def test_genuine_rows_pass_and_only_under_their_own_name(genuine: list[dict[str, Any]]) -> None:
    for row in genuine:
        check_row(copy.deepcopy(row), row["cell"])
    with pytest.raises(ValueError, match="name"):  # a real row renamed to another real cell
        check_row(copy.deepcopy(genuine[0]), genuine[1]["cell"])
    died = {k: genuine[0][k] for k in sweep.ROW_KEYS - {"status", "error"}} | {"status": "error", "error": "killed"}
    check_row(died, died["cell"])  # a worker that died: no timings
    for value in ([], "x", None, 3):
        with pytest.raises(ValueError, match="JSON object"):
            check_row(value, genuine[0]["cell"])


def test_rows_of_another_row_format_or_job_settings_are_stale(
    genuine: list[dict[str, Any]], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sweep, "ROW_FORMAT", sweep.ROW_FORMAT + 1)
    with pytest.raises(ValueError, match="fingerprint"):
        check_row(copy.deepcopy(genuine[0]), genuine[0]["cell"])
    monkeypatch.undo()
    monkeypatch.setitem(sweep.get_job("simulate").params, "policy", "planner")  # a changed default
    with pytest.raises(ValueError, match="fingerprint"):
        check_row(copy.deepcopy(genuine[0]), genuine[0]["cell"])


@pytest.mark.parametrize("change", [{"mean_steps": math.nan}, {"episodes": True}, {"extra": 1.0}])
def test_a_job_result_a_resume_would_refuse_is_an_error_row(monkeypatch: pytest.MonkeyPatch, change: dict) -> None:
    job = get_job("simulate")
    result = {**dict.fromkeys(job.columns, 1), **change}
    monkeypatch.setitem(JOBS, "simulate", dataclasses.replace(job, run=lambda cell, seed: result))
    row = run_cell("simulate", {"n_sheep": 3}, 0)
    assert row["status"] == "error" and "not finite numbers" in row["error"]


def test_finished_rows_reads_only_trustworthy_files_and_reports_the_rest_once(
    genuine: list[dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cells = tmp_path / "cells"
    cells.mkdir()
    good = genuine[0]
    (cells / f"{good['cell']}.json").write_text(json.dumps(good))
    (cells / f"{genuine[1]['cell']}.json").write_text(json.dumps(good))  # renamed
    (cells / "0123456789abcdef.json").write_text(json.dumps(good))  # renamed to no cell
    forged = _forge(genuine[2], FORGERIES["from scratch"]) | {"fields": genuine[2]["fields"]}
    (cells / f"{genuine[2]['cell']}.json").write_text(json.dumps(forged))
    (cells / "nan.json").write_text(json.dumps(_forge(good, _set("mean_steps", math.nan))))
    (cells / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (cells / "big.json").write_text(json.dumps(good) + " " * MAX_ROW_BYTES)
    (cells / "bin.json").write_bytes(b"\xff\xfe")
    (cells / "half.json").write_text('{"cell": ')
    (cells / "dir.json").mkdir()
    os.mkfifo(cells / "fifo.json")  # would block a plain read forever
    os.symlink("/dev/zero", cells / "zero.json")
    (cells / ".tmp-partial.json").write_text("{")  # an atomic write's temporary file: not a row, not reported
    assert finished_rows(tmp_path) == {good["cell"]: good}
    _one_line(capsys, "ignored 11 stale, damaged or forged cell files", "run again")


# -- one real sweep: forged rows are rerun, the genuine one is kept ---------------------------------
@pytest.fixture(scope="module")
def local_ray():
    init_ray(None, workers=2)
    yield
    ray.shutdown()


@pytest.mark.xdist_group("ray")  # starts an embedded Ray (tests/conftest.py)
def test_a_resumed_sweep_reruns_forged_rows_and_keeps_genuine_ones(
    local_ray: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = SweepSpec.from_dict(TINY)
    out = tmp_path / "sweep"
    first = run_sweep(spec, out, progress=False, plots=False)
    assert (first.ran, first.failed) == (3, 0)
    kept, forged, keyless = (out / "cells" / f"{c.id}.json" for c in expand(spec))
    kept_bytes, kept_mtime = kept.read_bytes(), kept.stat().st_mtime_ns
    real = json.loads(forged.read_text())
    forged.write_text(json.dumps({**real, "status": "ok", "mean_steps": 999999, "n_sheep": 777}))
    keyless.write_text(json.dumps({k: v for k, v in json.loads(keyless.read_text()).items() if k != "episodes"}))
    (out / "cells" / "fedcba9876543210.json").write_text(json.dumps({**real, "mean_steps": 999999}))
    capsys.readouterr()

    spec_file = _write(
        tmp_path / "tiny.toml", 'job = "simulate"\nseeds = [0, 1, 2]\n[fixed]\nmax_steps = 15\n[grid]\nn_sheep = [3]\n'
    )
    assert main(["sweep", str(spec_file), "--out", str(out), "--dry-run"]) == 0
    captured = capsys.readouterr()
    assert "1 finished, 2 to run" in captured.out and "ignored 3" in captured.err

    again = run_sweep(spec, out, progress=False, plots=False)
    assert (again.ran, again.failed, len(again.rows)) == (2, 0, 3)
    assert kept.read_bytes() == kept_bytes and kept.stat().st_mtime_ns == kept_mtime
    assert json.loads(forged.read_text())["mean_steps"] == real["mean_steps"]
    assert "ignored 3 stale, damaged or forged" in capsys.readouterr().err
    with open(out / "results.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [(r["n_sheep"], float(r["mean_steps"]) <= 15) for r in table] == [("3", True)] * 3
    assert "fingerprint" not in table[0]
