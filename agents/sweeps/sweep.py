"""``shepherd-phys sweep``: a grid of experiments run as Ray tasks, resumable, into one tidy table.

A spec (TOML, or flags) names a job (``agents.sweeps.jobs``), the fields to vary (``[grid]``),
the fields held fixed (``[fixed]``) and the seeds::

    job = "simulate"
    seeds = {first = 0, count = 20}        # or a list: [0, 1, 2]
    [fixed]
    policy = "strombom"
    [grid]
    n_sheep = [5, 10, 20]
    contacts = [true, false]

Every (cell, seed) is one Ray task and one row. A finished row is written at once to
``OUT/cells/<id>.json`` (atomically), so a stopped sweep loses at most the tasks in flight
and a rerun skips every finished row (failed rows are run again). ``id`` hashes the job, all
fields and the seed, so an edited spec reuses the rows it shares with the old one. A row is
reused only if it is one this code wrote for that cell (``check_row``: its file name is its
cell's id, its fingerprint matches, its keys and numbers are well formed); any other file in
``cells/`` is reported once and its cell runs again. At the
end the sweep writes ``results.csv`` (one row per cell and seed), ``summary.csv`` (one row
per cell: success rate with a 95 % Wilson interval, mean steps with a 95 % t interval,
mean contacts per kind) and ``plots/`` (success and steps against each varied field).

Ray (``agents.ray_runtime``): by default an embedded local Ray with one task per core,
listening on 127.0.0.1 only. On a cluster (on a trusted network: by default Ray's servers let
anyone who reaches them run code), start Ray on every machine (``ray start --head --port 6379``
on one, ``ray start --address HEAD:6379`` on the others, each with this project's dependencies
installed) and pass ``--address HEAD:6379``: the driver ships this checkout's ``shepherd_phys``
and ``agents`` packages to the workers and writes every row itself, so only files a cell reads
(checkpoints, a ``demos`` file) must exist on the workers.

Limits, checked before anything is expanded or run: a spec file is a regular file of at most
``MAX_SPEC_BYTES``, a sweep has at most ``MAX_SEEDS`` seeds and ``MAX_CELLS`` (cell, seed) pairs
(split a bigger study into several sweeps).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import stat
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.ray_runtime import run_tasks
from agents.sweeps.jobs import CONTACT_COLUMNS, JOBS, METRICS, TIMINGS, get_job, is_finite_number, run_cell
from shepherd_phys.fileio import atomic_path, parse_json, write_json_atomic
from shepherd_phys.settings import check_finite, parse_value

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

SPEC_KEYS = {"job", "seeds", "grid", "fixed"}
MARKER = "sweep.json"
Value = bool | int | float | str
MAX_SPEC_BYTES = 1_000_000
"""Largest spec file read (a spec is a few hundred bytes)."""
MAX_ROW_BYTES = 1_000_000
"""Largest ``cells/*.json`` read (a row is about a kilobyte)."""
MAX_SEEDS = 100_000
"""Most seeds a sweep takes."""
MAX_CELLS = 10_000
"""Most (cell, seed) pairs a sweep holds: checking, expanding and tabling more takes minutes."""
MAX_KEY_DEPTH = 8
"""Deepest table nesting in ``grid`` and ``fixed`` (``bc.epochs`` is 2)."""
ROW_FORMAT = 1
"""Bumped when a row's meaning changes, so rows written before are rerun rather than merged."""
ROW_KEYS = frozenset({"cell", "job", "seed", "fields", "fingerprint", "status", "error"})
"""The keys of every row besides its job's numbers (``Job.columns``) and the optional timings."""


# -- spec ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: ``grid`` maps each varied field to its values (spec order kept)."""

    job: str
    grid: dict[str, tuple[Value, ...]]
    fixed: dict[str, Value]
    seeds: tuple[int, ...]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepSpec:
        """Check the spec's shape (not yet its fields: see ``check_spec``)."""
        unknown = set(data) - SPEC_KEYS
        if unknown:
            raise ValueError(f"unknown spec keys {sorted(unknown)}; a spec has {sorted(SPEC_KEYS)}")
        if not isinstance(data.get("job"), str):
            raise ValueError(f"the spec needs job = {' | '.join(repr(name) for name in JOBS)}")
        grid, fixed = data.get("grid") or {}, data.get("fixed") or {}
        if not isinstance(grid, Mapping) or not isinstance(fixed, Mapping):
            raise ValueError("grid and fixed must be tables of field = value(s)")
        grid, fixed = _flatten(grid, "grid"), _flatten(fixed, "fixed")
        if not grid:
            raise ValueError("empty grid: give at least one field to vary, e.g. [grid] n_sheep = [5, 10]")
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise ValueError(f"grid.{key} must be a non-empty list of values, got {_short(values)}")
            for v in values:
                _check_value(f"grid.{key}", v)
            if len({json.dumps(v) for v in values}) != len(values):
                raise ValueError(f"grid.{key} repeats a value: {_short(values)}")
        for key, v in fixed.items():
            _check_value(f"fixed.{key}", v)
        both = set(grid) & set(fixed)
        if both:
            raise ValueError(f"fields both varied and fixed: {sorted(both)}")
        seeds = _seeds(data.get("seeds"))
        n_cells = math.prod(len(v) for v in grid.values()) * len(seeds)
        if n_cells > MAX_CELLS:
            raise ValueError(
                f"the spec has {n_cells} (cell, seed) pairs, more than the {MAX_CELLS} a sweep takes; "
                f"split it into several sweeps"
            )
        return cls(data["job"], {k: tuple(v) for k, v in grid.items()}, dict(fixed), seeds)

    def to_dict(self) -> dict[str, Any]:
        return {
            "job": self.job,
            "seeds": list(self.seeds),
            "grid": {k: list(v) for k, v in self.grid.items()},
            "fixed": dict(self.fixed),
        }


def _flatten(table: Mapping[str, Any], where: str, depth: int = 1) -> dict[str, Any]:
    """TOML's dotted keys (``bc.epochs = 3`` is ``{"bc": {"epochs": 3}}``) back to ``"bc.epochs"``."""
    if depth > MAX_KEY_DEPTH:
        raise ValueError(f"{where}: tables nest deeper than {MAX_KEY_DEPTH} levels")
    flat: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, Mapping):
            flat.update({f"{key}.{k}": v for k, v in _flatten(value, f"{where}.{key}", depth + 1).items()})
        else:
            flat[key] = value
    return flat


def _short(value: Any, limit: int = 200) -> str:
    """``repr(value)`` cut to ``limit`` characters, for messages about values of any size."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}..."


def _check_value(where: str, value: Any) -> None:
    numbers = isinstance(value, list) and all(isinstance(v, (int, float)) for v in value)
    if not isinstance(value, (bool, int, float, str)) and not numbers:
        raise ValueError(f"{where}: values must be numbers, booleans or strings, got {_short(value)}")


def _is_natural(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, Mapping) and set(value) == {"first", "count"}:
        first, count = value["first"], value["count"]
        if _is_natural(first) and _is_natural(count) and 1 <= count <= MAX_SEEDS:
            return tuple(range(first, first + count))
    elif isinstance(value, list) and 1 <= len(value) <= MAX_SEEDS and all(_is_natural(s) for s in value):
        if len(set(value)) == len(value):
            return tuple(value)
        raise ValueError(f"seeds repeat: {_short(value)}")
    raise ValueError(
        f"seeds must be 1 to {MAX_SEEDS} distinct integers >= 0, as a list or {{first = S, count = N}}, "
        f"got {_short(value)}"
    )


def _read_regular_file(path: Path, max_bytes: int, what: str) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``max_bytes``, else ``ValueError``.

    A FIFO or device is refused without reading it (``/dev/zero`` never ends, a FIFO blocks):
    checked before opening, and again on the opened file (non-blocking) in case it was swapped.
    """
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise ValueError(f"{what} {path}: not a regular file")
    with open(os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)), "rb") as fh:
        info = os.fstat(fh.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{what} {path}: not a regular file")
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ValueError(f"{what} {path}: larger than {max_bytes} bytes")
    return data


def load_spec(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The raw spec dict of a TOML file (``ValueError`` naming the file when it is not a small
    regular file of UTF-8 TOML)."""
    path = Path(path)
    data = _read_regular_file(path, MAX_SPEC_BYTES, "spec")
    try:
        return tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a valid TOML spec ({exc})") from exc
    except RecursionError:
        raise ValueError(f"{path}: not a valid TOML spec (nested too deeply)") from None


def apply_flags(
    data: dict[str, Any], job: str | None, grid: Sequence[str], fixed: Sequence[str], seeds: str | None
) -> dict[str, Any]:
    """The spec ``data`` with ``--job``, ``--grid F=V,V``, ``--set F=V`` and ``--seeds`` applied on top."""
    data = {**data, "grid": dict(data.get("grid") or {}), "fixed": dict(data.get("fixed") or {})}
    if job is not None:
        data["job"] = job
    for item, table, other in [(g, "grid", "fixed") for g in grid] + [(f, "fixed", "grid") for f in fixed]:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"expected FIELD=VALUE, got {item!r}")
        data[other].pop(key, None)
        values = [parse_value(t) for t in text.split(",")] if table == "grid" else parse_value(text)
        check_finite(key, text, values)
        data[table][key] = values
    if seeds is not None:
        first, sep, last = seeds.partition("-")
        try:  # a range as first and count: ``_seeds`` refuses too many before any list is built
            data["seeds"] = (
                {"first": int(first), "count": int(last) - int(first) + 1}
                if sep
                else [int(s) for s in seeds.split(",")]
            )
        except ValueError:
            raise ValueError(f"--seeds takes FIRST-LAST or S,S,...; got {seeds!r}") from None
    return data


# -- cells -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Cell:
    """One (cell, seed): all its fields, the varied ones, the seed and a stable id."""

    fields: dict[str, Value]
    varied: dict[str, Value]
    seed: int
    id: str


def cell_id(job: str, fields: Mapping[str, Value], seed: int) -> str:
    """The id (and ``cells/`` file name) of one (cell, seed): a hash of the job, all fields and the seed."""
    key = json.dumps([job, sorted(fields.items()), seed], sort_keys=True)
    return hashlib.sha1(key.encode()).hexdigest()[:16]


def fingerprint(job: str, fields: Mapping[str, Value], seed: int) -> str:
    """What a row depends on, hashed: the row format, job, fields, seed and the job's settings
    with their defaults filled in (``Job.split``), so a changed default reruns its rows."""
    material = {
        "format": ROW_FORMAT,
        "job": job,
        "fields": dict(fields),
        "seed": seed,
        "settings": dataclasses.asdict(get_job(job).split(fields)),
    }
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()


def expand(spec: SweepSpec) -> list[Cell]:
    """Every (grid point, seed), grid points in spec order (last field fastest), then seeds."""
    cells = []
    for values in itertools.product(*spec.grid.values()):
        varied = dict(zip(spec.grid, values))
        fields = {**varied, **spec.fixed}
        cells.extend(Cell(fields, varied, seed, cell_id(spec.job, fields, seed)) for seed in spec.seeds)
    return cells


def check_spec(spec: SweepSpec) -> list[Cell]:
    """The spec's cells, once every grid point passed its job's checks (``ValueError`` naming it)."""
    job = get_job(spec.job)
    cells = expand(spec)
    for cell in cells[:: len(spec.seeds)]:
        try:
            job.check(job.split(cell.fields))
        except ValueError as exc:
            raise ValueError(f"cell {cell.varied}: {exc}") from None
    return cells


# -- output folder ---------------------------------------------------------------------------------
def check_out(out: Path) -> None:
    """Refuse an ``out`` that is a file, or a non-empty folder no sweep wrote."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise ValueError(f"{out}: not empty and not a sweep folder (no {MARKER}); choose another --out")


def prepare_out(out: Path, spec: SweepSpec) -> None:
    """Make ``out`` a sweep folder (new, empty, or one a sweep wrote before) and record the spec."""
    check_out(out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / MARKER, spec.to_dict())


def check_row(row: Any, name: str) -> None:
    """``ValueError`` saying why, unless ``row`` (read from ``cells/<name>.json``) is one ``_record``
    wrote: ``name`` is the id of its job, fields and seed, its fingerprint is theirs, it has exactly
    the keys of its status and job, and its numbers are finite (a rate in [0, 1], episodes >= 1)."""
    if not isinstance(row, dict):
        raise ValueError("not a JSON object")
    job, fields, seed = row.get("job"), row.get("fields"), row.get("seed")
    if not isinstance(job, str) or not isinstance(fields, dict) or not _is_natural(seed):
        raise ValueError("no job, fields and seed")
    for key, value in fields.items():
        _check_value(f"field {key}", value)
    if name != cell_id(job, fields, seed) or row.get("cell") != name:
        raise ValueError("its name and cell are not the id of its job, fields and seed")
    if row.get("fingerprint") != fingerprint(job, fields, seed):
        raise ValueError("its fingerprint is not that of its job, fields, seed and settings")
    status, error = row.get("status"), row.get("error")
    columns = get_job(job).columns if status == "ok" else ()
    if status not in ("ok", "error") or not isinstance(error, str) or (error == "") != (status == "ok"):
        raise ValueError('status must be "ok" with no error, or "error" with one')
    keys = set(row) - set(TIMINGS)
    if keys != ROW_KEYS | set(columns):
        raise ValueError(f"keys missing or unexpected: {sorted(keys ^ (ROW_KEYS | set(columns)))}")
    bad = [k for k in (*columns, *TIMINGS) if k in row and not is_finite_number(row[k])]
    if columns and not bad:
        bad += [] if 0 <= row["success_rate"] <= 1 else ["success_rate"]
        bad += [] if isinstance(row["episodes"], int) and row["episodes"] >= 1 else ["episodes"]
    if bad:
        raise ValueError(f"malformed numbers: {bad}")


def finished_rows(out: Path) -> dict[str, dict[str, Any]]:
    """The rows in ``out/cells`` that pass ``check_row``, by cell id. Every other file (unreadable,
    stale, renamed, forged) is reported in one line on stderr and left out: its cell runs again."""
    rows, ignored = {}, []
    for path in sorted((out / "cells").glob("[!.]*.json")):
        try:
            row = parse_json(_read_regular_file(path, MAX_ROW_BYTES, "cell file").decode("utf-8"), "cell file")
            check_row(row, path.stem)
        except (ValueError, OSError) as exc:  # a UnicodeDecodeError is a ValueError
            ignored.append(f"{path.name}: {exc}")
            continue
        rows[path.stem] = row
    if ignored:
        print(
            f"sweep: ignored {len(ignored)} stale, damaged or forged cell files in {out / 'cells'} "
            f"(first: {ignored[0]}); their cells run again",
            file=sys.stderr,
        )
    return rows


def resumable_rows(out: Path, spec: SweepSpec, cells: Sequence[Cell]) -> dict[str, dict[str, Any]]:
    """The ``finished_rows`` of ``cells`` by id, each with exactly its cell's job, fields and seed."""
    found = finished_rows(out)
    return {
        c.id: row
        for c in cells
        if (row := found.get(c.id)) is not None
        and (row["job"], row["seed"]) == (spec.job, c.seed)
        and json.dumps(row["fields"], sort_keys=True) == json.dumps(c.fields, sort_keys=True)
    }


def _record(out: Path, cell: Cell, job: str, result: Mapping[str, Any]) -> dict[str, Any]:
    row = {
        "cell": cell.id,
        "job": job,
        "seed": cell.seed,
        "fields": cell.fields,
        "fingerprint": fingerprint(job, cell.fields, cell.seed),
        **result,
    }
    write_json_atomic(out / "cells" / f"{cell.id}.json", row)
    return row


# -- running ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepOutcome:
    rows: list[dict[str, Any]]
    """Rows of every (cell, seed) of the spec that has one, in cell order."""
    ran: int
    """Number of (cell, seed) run by this call."""
    failed: int
    """Number of rows in ``rows`` with an error."""
    missing: int
    """Number of (cell, seed) of the spec without a finished row (``max_cells`` or a stop)."""


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike[str],
    address: str | None = None,
    max_cells: int | None = None,
    progress: bool = True,
    plots: bool = True,
) -> SweepOutcome:
    """Run the spec's unfinished (cell, seed) pairs on Ray, then write the tables and plots."""
    from tqdm.auto import tqdm

    if max_cells is not None and (not _is_natural(max_cells) or max_cells < 1):
        raise ValueError(f"max_cells must be an integer >= 1, got {max_cells!r}")
    out = Path(out)
    cells = check_spec(spec)
    prepare_out(out, spec)
    rows = resumable_rows(out, spec, cells)
    todo = [c for c in cells if rows.get(c.id, {}).get("status") != "ok"]
    if max_cells is not None:
        todo = todo[:max_cells]
    ran = 0
    try:
        if todo:
            with tqdm(total=len(todo), desc=f"sweep {spec.job}", unit="cell", disable=not progress) as bar:
                for i, result, error in run_tasks(run_cell, [(spec.job, c.fields, c.seed) for c in todo], address):
                    cell = todo[i]
                    if error is not None:  # the worker died (crash, out of memory): run_cell itself never raises
                        result = {"status": "error", "error": error}
                    rows[cell.id] = _record(out, cell, spec.job, result)
                    ran += 1
                    if result["status"] != "ok":
                        tqdm.write(
                            f"sweep: cell {cell.varied} seed {cell.seed} failed: {result['error']}", file=sys.stderr
                        )
                    bar.update()
    finally:  # also on Ctrl-C: the table shows what is done
        mine = [rows[c.id] for c in cells if c.id in rows]
        write_outputs(out, spec, mine, plots=plots)
    failed = sum(r["status"] != "ok" for r in mine)
    return SweepOutcome(mine, ran, failed, len(cells) - len(mine))


# -- tables ----------------------------------------------------------------------------------------
def table_rows(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[dict[str, Any]]]:
    """Flat rows for ``results.csv``: ids, varied fields, fixed fields, status, metrics, the rest."""
    flat = [
        {
            "cell": r["cell"],
            "seed": r["seed"],
            **r["fields"],
            **{k: v for k, v in r.items() if k not in ("cell", "seed", "fields", "job", "fingerprint")},
        }
        for r in rows
    ]
    head = list(dict.fromkeys(["cell", "seed", *spec.grid, *spec.fixed, "status", "error", *METRICS]))  # once each
    rest = sorted({k for r in flat for k in r} - set(head))
    return head + rest, flat


def _write_csv(path: Path, columns: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: json.dumps(v) if isinstance(v, list) else v for k, v in row.items()})


def wilson(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return min(max(centre - half, 0.0), p), max(min(centre + half, 1.0), p)  # rounding at p = 0 or 1


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t interval (NaN for one value)."""
    from scipy.stats import t

    x = np.asarray(values, dtype=np.float64)
    if len(x) < 2:
        return float(x.mean()) if len(x) else math.nan, math.nan
    return float(x.mean()), float(t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


def aggregate(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Success rate and steps over ``rows`` (one cell's seeds, or pooled), with 95 % intervals.

    Success: the Wilson interval of all the rows' episodes pooled; when the rows are rates over
    several episodes each (e.g. one AL-IRL training seed each), widened to cover the t interval
    across rows too, so the spread between training seeds counts.
    """
    ok = [r for r in rows if r["status"] == "ok"]
    out: dict[str, Any] = {"rows": len(ok), "failed": len(rows) - len(ok), "episodes": sum(r["episodes"] for r in ok)}
    if not ok:
        return out
    rates = [r["success_rate"] for r in ok]
    mean = float(np.mean(rates))
    lo, hi = wilson(sum(r["success_rate"] * r["episodes"] for r in ok), out["episodes"])
    if len(ok) > 1 and any(r["episodes"] > 1 for r in ok):
        _, half = mean_ci(rates)
        lo, hi = min(lo, max(mean - half, 0.0)), max(hi, min(mean + half, 1.0))
    out.update(success_rate=mean, success_lo=lo, success_hi=hi)
    out["mean_steps"], out["steps_ci"] = mean_ci([r["mean_steps"] for r in ok])
    for col in CONTACT_COLUMNS:
        if all(col in r for r in ok):
            out[col], out[f"{col}_ci"] = mean_ci([r[col] for r in ok])
    return out


def summary_rows(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One aggregate row per grid point that has rows, in grid order."""
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(json.dumps([r["fields"][k] for k in spec.grid]), []).append(r)
    return [{**dict(zip(spec.grid, json.loads(key))), **aggregate(g)} for key, g in groups.items()]


def markdown_summary(spec: SweepSpec, summary: Sequence[Mapping[str, Any]]) -> str:
    """The summary as a Markdown table (success with its 95 % interval, steps ± 95 % CI, contacts)."""
    contacts = [c for c in CONTACT_COLUMNS if any(c in s for s in summary)]
    head = [
        *spec.grid,
        "seeds",
        "success [95 % CI]",
        "steps ± 95 % CI",
        *(c.removeprefix("contacts_") for c in contacts),
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        cells = [str(s[k]) for k in spec.grid] + [f"{s['rows']}" + (f" ({s['failed']} failed)" if s["failed"] else "")]
        if s["rows"]:
            cells += [
                f"{s['success_rate']:.0%} [{s['success_lo']:.0%}, {s['success_hi']:.0%}]",
                f"{s['mean_steps']:.0f} ± {_num(s['steps_ci'], '.0f')}",
            ]
            cells += [_num(s.get(c, math.nan), ".0f") for c in contacts]
        else:
            cells += ["-"] * (2 + len(contacts))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _num(x: float, fmt: str) -> str:
    return "-" if x is None or math.isnan(x) else format(x, fmt)


def write_outputs(out: Path, spec: SweepSpec, rows: Sequence[Mapping[str, Any]], plots: bool = True) -> None:
    """``results.csv``, ``summary.csv`` and (with ``plots``) ``plots/*.png`` from ``rows``."""
    columns, flat = table_rows(spec, rows)
    _write_csv(out / "results.csv", columns, flat)
    summary = summary_rows(spec, rows)
    _write_csv(out / "summary.csv", list(dict.fromkeys(k for s in summary for k in s)), summary)
    if plots and any(r["status"] == "ok" for r in rows):
        plot_sweep(spec, rows, out / "plots")


# -- plots -----------------------------------------------------------------------------------------
MAX_LINES = 6
"""Against one field, at most this many lines: one per combination of the other varied fields with
the fewest values that fit, pooled over the rest."""


def _is_numeric(values: Sequence[Value]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _point(rows: Sequence[Mapping[str, Any]], metric: str) -> tuple[float, float, float]:
    """(value, lower, upper) of ``metric`` over ``rows`` with its 95 % interval."""
    agg = aggregate(rows)
    if metric == "success_rate":
        return tuple(agg.get(k, math.nan) for k in ("success_rate", "success_lo", "success_hi"))
    y = agg.get(metric, math.nan)
    ci = agg.get("steps_ci" if metric == "mean_steps" else f"{metric}_ci", math.nan)
    return y, y - ci, y + ci


def plot_sweep(spec: SweepSpec, rows: Sequence[Mapping[str, Any]], folder: Path) -> list[Path]:
    """Per varied field: ``success_steps_vs_<field>.png`` (success rate and steps, 95 % intervals)
    and, when the rows hold contact counts, ``contacts_vs_<field>.png`` (mean per episode per kind)."""
    ok = [r for r in rows if r["status"] == "ok"]
    figures = [("success_steps", [("success_rate", "success rate"), ("mean_steps", "steps")])]
    if all(c in r for r in ok for c in CONTACT_COLUMNS):
        figures.append(
            (
                "contacts",
                [(c, c.removeprefix("contacts_").replace("_", "-") + " contacts / episode") for c in CONTACT_COLUMNS],
            )
        )
    return [
        _plot_field(spec, ok, field, metrics, folder / f"{prefix}_vs_{field}.png")
        for field in spec.grid
        for prefix, metrics in figures
    ]


def _plot_field(
    spec: SweepSpec, ok: Sequence[Mapping[str, Any]], field: str, metrics: Sequence[tuple[str, str]], path: Path
) -> Path:
    from agents.evaluation.plots import new_figure, save_figure

    values = spec.grid[field]
    others: list[str] = []  # one line per combination of these; the rest are pooled
    for key in sorted((k for k in spec.grid if k != field), key=lambda k: len(spec.grid[k])):
        if math.prod(len(spec.grid[k]) for k in [*others, key]) <= MAX_LINES:
            others.append(key)
    others = [k for k in spec.grid if k in others]
    pooled = [k for k in spec.grid if k != field and k not in others]
    combos = list(itertools.product(*(spec.grid[k] for k in others)))
    numeric = _is_numeric(values)
    xs = np.asarray(values, dtype=np.float64) if numeric else np.arange(len(values), dtype=np.float64)
    log = numeric and xs.min() > 0 and xs.max() / xs.min() >= 20
    shape = (1, len(metrics)) if len(metrics) <= 2 else (2, 2)
    fig = new_figure(4.2 * shape[1], 3.4 * shape[0])
    for i, (metric, label) in enumerate(metrics):
        ax = fig.add_subplot(*shape, i + 1)
        for j, combo in enumerate(combos):
            sel = [r for r in ok if all(r["fields"][k] == v for k, v in zip(others, combo))]
            y, lo, hi = np.array([_point([r for r in sel if r["fields"][field] == v], metric) for v in values]).T
            err = np.clip(np.nan_to_num(np.stack([y - lo, hi - y]), nan=0.0), 0.0, None)  # rounding at 0 and 1
            offset = j - (len(combos) - 1) / 2  # side by side, so error bars do not hide each other
            span = float(np.ptp(xs)) or 1.0
            x = xs * (1 + 0.03 * offset) if log else xs + (0.015 * span if numeric else 0.06) * offset
            name = ", ".join(f"{k}={v}" for k, v in zip(others, combo)) or "all cells"
            ax.errorbar(x, y, yerr=err, marker="o", ms=4, capsize=3, label=name)
        if log:
            ax.set_xscale("log")
            ax.minorticks_off()
        ax.set_xticks(xs, [str(v) for v in values])
        if not numeric:
            ax.set_xlim(-0.5, len(values) - 0.5)
        if metric == "success_rate":
            ax.set_ylim(-0.03, 1.03)
        ax.set(xlabel=field, ylabel=label)
        ax.grid(alpha=0.3)
    fig.axes[0].legend(fontsize=7, title=f"pooled over {', '.join(pooled)}" if pooled else None, title_fontsize=7)
    fig.suptitle(f"sweep {spec.job}: against {field} (mean, 95 % CI)", fontsize=9)
    return save_figure(fig, path)


# -- CLI -------------------------------------------------------------------------------------------
