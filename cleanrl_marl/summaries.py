"""Per-run CSV summaries of TensorBoard event files: what the runner writes and the figures read.

    python -m cleanrl_marl.plots summarize runs/<run> ... --experiment NAME   # event folders made by hand

A summary (written by cleanrl_marl.runner right after a run succeeds) is a small CSV: ``# name:
value`` header lines (the run's env, algorithm, seed, grid point, script arguments, ...) and rows
``key,step,value,count``: each logged key averaged over bins of env steps. cleanrl_marl.plots draws
the figures and judges the claims from them; docs/experiments.md has more. Needs neither
matplotlib nor scipy.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_BIN_STEPS = 5_000  # 300 points for the paper's 1.5M steps; 25 logged points of 8 MPE episodes each
SUMMARY_KEYS = ("charts/episodic_return", "charts/episodic_length", "charts/SPS", "losses/qf1_values",
                "eval/", "qbias/")  # a trailing "/" takes every key under it


def run_stem(env: str, algorithm: str, seed: str | int, grid: Sequence[str] = ()) -> str:
    """A run's name and its summary's file stem: ``<env>__<algorithm>__<seed>[__<name>=<value>...]``."""
    return "__".join([env, algorithm, str(seed), *grid])


@dataclass
class Curve:
    """One key of one run: bin steps (the last logged step of each bin), bin means, episodes (or points) per bin."""

    steps: np.ndarray
    values: np.ndarray
    counts: np.ndarray


@dataclass
class RunSummary:
    """One run as its summary holds it: the header's metadata and one curve per key."""

    metadata: dict[str, str]
    curves: dict[str, Curve]

    def field(self, name: str) -> str:
        """A metadata entry (``env``, ``algorithm``, ``seed``, ...) or a grid argument (``alpha``); "default" if unset."""
        if name in self.metadata and name != "grid":
            return self.metadata[name]
        grid = dict(item.split("=", 1) for item in self.metadata.get("grid", "").split())
        return grid.get(name, "default")

    def wall_seconds_per_run(self) -> float:
        """The run's process's wall time, shared among the seeds it trained (``seeds_in_process``, "3-7")."""
        first, _, last = self.field("seeds_in_process").partition("-")
        seeds = int(last) - int(first) + 1 if last else 1
        return float(self.field("wall_seconds")) / seeds

    def curve(self, key: str) -> Curve:
        """The curve of ``key``; a clear error naming the run if it was not logged."""
        if key not in self.curves:
            raise ValueError(f"run {self.metadata.get('name') or self.metadata} has no key {key!r} "
                           f"(it has {sorted(self.curves)})")
        return self.curves[key]


def episodes_per_point(key: str, metadata: Mapping[str, str]) -> int:
    """How many episodes one logged value of ``key`` averages (1 for keys that are not episode returns).

    A training point is the mean of the episodes that ended at one step, one per env copy at
    most: exactly ``num_envs`` on the MPE tasks, whose copies all end together."""
    if key.startswith("charts/episodic_"):
        return int(metadata.get("num_envs", 1))
    if key.startswith("eval/episodic_"):
        return int(metadata.get("eval_episodes", 1))
    return 1


def _selected(key: str, keys: Sequence[str]) -> bool:
    return any(key.startswith(k) if k.endswith("/") else key == k for k in keys)


def _hyperparameters(accumulator) -> dict[str, str]:
    # the scripts log their arguments as CleanRL's markdown table "|param|value|"
    if "hyperparameters/text_summary" not in accumulator.Tags().get("tensors", []):
        return {}
    text = accumulator.Tensors("hyperparameters/text_summary")[0].tensor_proto.string_val[0].decode()
    rows = (line.strip("|").split("|", 1) for line in text.splitlines()[2:])
    return {row[0]: row[1] for row in rows if len(row) == 2}


def _logged_argument(hyperparameters: Mapping[str, str], name: str, event_dir: str | Path) -> str:
    field_name = name.replace("-", "_")  # --num-candidates is logged as num_candidates
    if field_name not in hyperparameters:
        raise ValueError(f"{event_dir}: the run logged no argument {name!r} "
                         f"(it logged: {', '.join(sorted(hyperparameters)) or 'no arguments'})")
    return hyperparameters[field_name]


def summarize_events(event_dir: str | Path, metadata: Mapping[str, str] | None = None,
                     bin_steps: int = DEFAULT_BIN_STEPS, keys: Sequence[str] = SUMMARY_KEYS,
                     grid_names: Sequence[str] = ()) -> str:
    """The CSV summary of one run's event folder: ``metadata`` plus the run's own arguments, and binned curves.

    ``grid_names`` (script arguments, e.g. ``("beta",)``) become the run's grid point, read from the
    arguments the run logged, as the runner records the grid it swept.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    if bin_steps < 1:
        raise ValueError(f"bin_steps must be positive, got {bin_steps}")
    accumulator = EventAccumulator(str(event_dir), size_guidance={"scalars": 0, "tensors": 0})
    accumulator.Reload()
    hyperparameters = _hyperparameters(accumulator)
    header = {"env": hyperparameters.get("env", ""), "algorithm": hyperparameters.get("exp_name", ""),
              "seed": hyperparameters.get("seed", ""), **(metadata or {})}
    if grid_names:
        header["grid"] = " ".join(f"{name}={_logged_argument(hyperparameters, name, event_dir)}" for name in grid_names)
    for name in ("num_envs", "eval_episodes", "total_timesteps"):
        header.setdefault(name, hyperparameters.get(name, ""))
    header.setdefault("bin_steps", str(bin_steps))
    out = io.StringIO()
    for name, value in header.items():
        out.write(f"# {name}: {value}\n")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["key", "step", "value", "count"])
    for key in sorted(k for k in accumulator.Tags()["scalars"] if _selected(k, keys)):
        events = accumulator.Scalars(key)
        steps = np.array([e.step for e in events], dtype=np.int64)
        values = np.array([e.value for e in events], dtype=np.float64)
        bins = steps // bin_steps
        per_point = episodes_per_point(key, header)
        for b in np.unique(bins):
            in_bin = bins == b
            writer.writerow([key, int(steps[in_bin].max()), f"{values[in_bin].mean():.6g}", int(in_bin.sum()) * per_point])
    return out.getvalue()


def parse_summary(text: str, name: str = "") -> RunSummary:
    """A summary from its CSV text (``name``, usually the file's stem, goes into the metadata)."""
    lines = text.splitlines()
    header = [line for line in lines if line.startswith("# ")]
    metadata = {"name": name, **dict(line[2:].partition(": ")[::2] for line in header)}
    rows: dict[str, list[tuple[int, float, int]]] = defaultdict(list)
    for row in csv.DictReader(lines[len(header):]):
        rows[row["key"]].append((int(row["step"]), float(row["value"]), int(row["count"])))
    curves = {key: Curve(*(np.array(column) for column in zip(*sorted(points)))) for key, points in rows.items()}
    return RunSummary(metadata, curves)


def read_summary(path: str | Path) -> RunSummary:
    """Read one summary CSV."""
    return parse_summary(Path(path).read_text(), Path(path).stem)


def load_summaries(folders: str | Path | Sequence[str | Path], only: Mapping[str, Sequence[str]] | None = None,
                   defaults: Mapping[str, str] | None = None,
                   exclude: Sequence[Mapping[str, str]] = ()) -> list[RunSummary]:
    """Every summary in ``folders`` (one folder or several), keeping those whose fields match ``only``
    (e.g. ``{"env": ["simple_spread"]}``) and dropping those that match every field of one of ``exclude``
    (e.g. ``[{"experiment": "scoring_stall", "algorithm": "m2atd3"}]``: one experiment's runs of one algorithm).

    ``defaults`` gives a grid argument's value for the runs that did not set it, e.g. ``{"alpha": "0.5"}``
    for M2ATD3 runs made with the script's default, so that they join a sweep's ``alpha=0.5`` line."""
    folders = [folders] if isinstance(folders, (str, Path)) else list(folders)
    summaries = []
    for folder in folders:
        # <env>__<algorithm>__<seed>...: seed 10 after seed 9, so per-run lists read in seed order
        paths = sorted(Path(folder).glob("*.csv"), key=lambda path: _in_seed_order(path.stem))
        if not paths:
            raise FileNotFoundError(f"no summaries (*.csv) in {folder}")
        summaries += [read_summary(p) for p in paths]
    for name, value in (defaults or {}).items():
        for summary in summaries:
            if summary.field(name) == "default":
                summary.metadata["grid"] = f"{summary.metadata.get('grid', '')} {name}={value}".strip()
    for name, allowed in (only or {}).items():
        summaries = [s for s in summaries if s.field(name) in allowed]
    for dropped in exclude:
        summaries = [s for s in summaries if any(s.field(name) != value for name, value in dropped.items())]
    if not summaries:
        excluded = f" and none of {list(exclude)}" if exclude else ""
        raise ValueError(f"no summary in {', '.join(map(str, folders))} matches {dict(only or {})}{excluded}")
    return summaries


def as_number(text: str) -> float:
    """``text`` as a number, or infinity where it is none (numbers sort by value, before the words)."""
    try:
        return float(text)
    except ValueError:
        return math.inf


def _in_seed_order(stem: str) -> tuple:
    # <env>__<algorithm>__<seed>[__<name>=<value>...]: seed 10 after seed 9, grid values by value
    return tuple((as_number(part), part) for part in stem.replace("__", " ").replace("=", " ").split())


def summarize_main(argv: Sequence[str]) -> None:
    """``python -m cleanrl_marl.plots summarize RUN_DIR ...``: summaries of event folders made without the runner."""
    parser = argparse.ArgumentParser(prog="python -m cleanrl_marl.plots summarize",
                                     description="write CSV summaries of event folders")
    parser.add_argument("event_dirs", nargs="+", type=Path, help="runs/<run> folders")
    parser.add_argument("--experiment", required=True, help="the summaries' folder name")
    parser.add_argument("--summaries", type=Path, default=Path("benchmark") / "summaries")
    parser.add_argument("--bin-steps", type=int, default=DEFAULT_BIN_STEPS)
    parser.add_argument("--grid", nargs="+", default=[], metavar="NAME",
                        help="script arguments that make the runs' grid point, read from each run's logged "
                             "arguments (e.g. beta: the figures' --lines beta then splits the runs)")
    args = parser.parse_args(argv)
    folder = args.summaries / args.experiment
    folder.mkdir(parents=True, exist_ok=True)
    for event_dir in args.event_dirs:
        text = summarize_events(event_dir, {"experiment": args.experiment}, args.bin_steps, grid_names=args.grid)
        summary = parse_summary(text)
        stem = run_stem(summary.field("env"), summary.field("algorithm"), summary.field("seed"),
                        summary.metadata.get("grid", "").split())
        path = folder / f"{stem}.csv"
        path.write_text(text)
        print(f"wrote {path}")
