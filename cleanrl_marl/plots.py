"""The paper's figures, final-value tables and verdicts, drawn from the runs' CSV summaries (cleanrl_marl.summaries).

    python -m cleanrl_marl.plots fig6 --summaries benchmark/summaries/fig6
    python -m cleanrl_marl.plots fig7 --summaries benchmark/summaries/fig7 --claims "alpha=0.5>alpha=0.2"
    python -m cleanrl_marl.plots fig12 --summaries benchmark/summaries/fig12 --test bootstrap
    python -m cleanrl_marl.plots fig5 --summaries benchmark/summaries/fig5
    python -m cleanrl_marl.plots battle_hard --summaries DIR_A DIR_B --lines experiment --claims "a>b"   # tank battle
    python -m cleanrl_marl.plots summarize runs/<run> ... --experiment NAME   # event folders made by hand

A summary (cleanrl_marl.summaries: written by cleanrl_marl.runner right after a run succeeds, or by
``summarize`` above) holds each logged key of one run binned over env steps. Figures show the mean
over runs with a shaded 95% t-interval; each claim "A > B" is judged on the runs' final values by
Welch's t-test or a bootstrap of the difference of means (the statistics: cleanrl_marl.run_statistics).
docs/experiments.md has more.

matplotlib and scipy are imported only where a figure or a test needs them (``pip install -e .[plots]``).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cleanrl_marl.run_statistics import CONFIDENCE, TESTS, Band, Verdict, judge_claims, mean_band, mean_ci
from cleanrl_marl.summaries import RunSummary, as_number, load_summaries, summarize_main

DISPLAY_NAMES = {"maddpg": "MADDPG", "matd3": "MATD3", "m2atd3": "M2ATD3", "mastd3": "MASTD3", "mathd3": "MATHD3"}


@dataclass(frozen=True)
class FinalValue:
    """What a run's final value averages: a logged key over its last ``points`` points (episodes or checkpoints)."""

    key: str
    points: int
    unit: str


FINAL_VALUES = {
    "train": FinalValue("charts/episodic_return", 1000, "episodes"),
    "eval": FinalValue("eval/episodic_return", 50, "episodes"),
    "bias": FinalValue("qbias/bias", 5, "checkpoints"),  # the Q-bias tool's points
    "true_value": FinalValue("qbias/true_value", 5, "checkpoints"),
    # tank battle: a run's win rate against the hard bot over its last 10 evaluations (200 episodes at the
    # defaults): one checkpoint's rate swings by tens of points from one evaluation to the next
    "win_hard": FinalValue("eval/bot_hard/win_rate", 10, "evaluations"),
}


def final_value(summary: RunSummary, key: str, episodes: int) -> float:
    """The mean of ``key`` over the run's last ``episodes`` episodes (bins weighted by their episodes)."""
    curve = summary.curve(key)
    weights = np.zeros(len(curve.counts))
    remaining = episodes
    for i in range(len(curve.counts) - 1, -1, -1):  # from the end; the oldest bin may count in part
        weights[i] = min(curve.counts[i], remaining)
        remaining -= weights[i]
        if remaining <= 0:
            break
    return float(np.average(curve.values, weights=weights))


# ---------------------------------------------------------------- figures


@dataclass(frozen=True)
class FigureSpec:
    """What one figure shows: the keys, how runs are split into panels and lines, the final value and claims."""

    title: str
    keys: tuple[str, ...]
    ylabel: str
    panel_by: tuple[str, ...]
    line_by: tuple[str, ...]
    final: str | None = "train"  # a FINAL_VALUES entry, or None for no table
    final_episodes: int | None = None  # default: FINAL_VALUES[final].points
    claims: tuple[str, ...] = ()
    value_range: tuple[float, float] | None = None  # where the values can lie (rates: 0 to 1); bands are cut there

    @property
    def final_key(self) -> str:
        """The key whose last episodes give a run's final value."""
        return FINAL_VALUES[self.final].key

    @property
    def episodes(self) -> int:
        """How many of the last episodes a final value averages."""
        return self.final_episodes or FINAL_VALUES[self.final].points


FIGURES = {
    "fig5": FigureSpec("Q-value estimate and true value (Fig. 5)", ("qbias/estimate", "qbias/true_value"),
                       "Q value", ("env", "algorithm"), (), final=None),
    # Fig. 5's claims on the bias itself: its sign per algorithm (against 0) and M2ATD3 / MASTD3 beside MATD3
    "fig5_bias": FigureSpec("Q-value bias: estimate - true value (Fig. 5)", ("qbias/bias",), "Q estimate - true value",
                            ("env",), ("algorithm",), final="bias",
                            claims=("maddpg>0", "0>matd3", "0>m2atd3", "0>mastd3", "m2atd3>matd3", "mastd3>matd3")),
    # Fig. 5's last claim: the three new algorithms' policies have a higher true value than MADDPG's
    "fig5_true": FigureSpec("True value of the policies (Fig. 5)", ("qbias/true_value",),
                            "true value (discounted return)", ("env",), ("algorithm",), final="true_value",
                            claims=("matd3>maddpg", "m2atd3>maddpg", "mastd3>maddpg")),
    "fig6": FigureSpec("Team return on the MPE tasks (Fig. 6)", ("charts/episodic_return",), "episodic team return",
                       ("env",), ("algorithm",), claims=("m2atd3>matd3", "mastd3>matd3", "matd3>maddpg")),
    "fig7": FigureSpec("M2ATD3's alpha (Fig. 7)", ("charts/episodic_return",), "episodic team return",
                       ("env",), ("alpha",), claims=("alpha=0.5>alpha=0.2", "alpha=0.5>alpha=0.8")),
    "fig12": FigureSpec("Evaluation return on the tank tasks (Fig. 12)", ("eval/episodic_return",),
                        "evaluation team return", ("env",), ("algorithm",), final="eval",
                        claims=("m2atd3>matd3", "mastd3>matd3", "matd3>maddpg")),
    # tank battle: the deterministic team's win rate against each scripted bot over training (no claim of the paper's)
    "battle": FigureSpec("Win rate against the scripted bots (tank battle)",
                         ("eval/bot_easy/win_rate", "eval/bot_hard/win_rate"), "evaluation win rate",
                         ("env",), ("algorithm",), final=None, value_range=(0.0, 1.0)),
    # the same against the hard bot alone, with the final-value table (and claims such as "a>b" between experiments)
    "battle_hard": FigureSpec("Win rate against the hard bot (tank battle)", ("eval/bot_hard/win_rate",),
                              "evaluation win rate", ("env",), ("algorithm",), final="win_hard", value_range=(0.0, 1.0)),
}


def field_label(name: str, value: str) -> str:
    """How a field's value reads in a title or a legend (``MATD3``, ``alpha=0.5``, ``simple_spread``)."""
    if name == "algorithm":
        return DISPLAY_NAMES.get(value, value)
    if name in ("env", "experiment"):
        return value
    return f"{name}={value}"


def group(summaries: Sequence[RunSummary], fields: Sequence[str],
          all_runs: Sequence[RunSummary] | None = None) -> dict[str, list[RunSummary]]:
    """Runs grouped by the labels of ``fields``.

    A field with one value across ``all_runs`` (default: ``summaries``) is left out of the labels."""
    reference = summaries if all_runs is None else all_runs
    varying = [f for f in fields if len({s.field(f) for s in reference}) > 1] or list(fields)
    groups: dict[str, list[RunSummary]] = defaultdict(list)
    for summary in summaries:
        groups[" / ".join(field_label(f, summary.field(f)) for f in varying)].append(summary)
    return dict(sorted(groups.items(), key=lambda item: _natural_order(item[0])))


def _natural_order(label: str) -> tuple:
    # the paper's order of the algorithms, numbers by value, everything else alphabetically
    order = {name: i for i, name in enumerate(DISPLAY_NAMES.values())}
    parts = label.replace("=", " ").replace("/", " ").split()
    return tuple((order.get(p, len(order)), as_number(p), p) for p in parts)


def line_groups(summaries: Sequence[RunSummary], spec: FigureSpec,
                all_runs: Sequence[RunSummary]) -> dict[str, tuple[str, list[RunSummary]]]:
    """One panel's lines: label -> (key, runs); the key joins the label when the figure has several keys.

    Labels are made over ``all_runs``, so that a line is called the same in every panel."""
    lines = {}
    by_label = group(summaries, spec.line_by, all_runs) if spec.line_by else {"": list(summaries)}
    for key in spec.keys:
        for label, runs in by_label.items():
            # "qbias/true_value/agent_0" -> "true value/agent 0": the key without its section
            key_name = key.split("/", 1)[-1].replace("_", " ") if len(spec.keys) > 1 else ""
            lines[" ".join(part for part in (label, key_name) if part)] = (key, runs)
    return lines


def _format_steps(x: float, _position=None) -> str:
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:g}{suffix}"
    return f"{x:g}"


def draw_figure(bands: Mapping[str, Mapping[str, Band]], out_stem: str | Path, title: str, ylabel: str,
                xlabel: str = "env steps", floors: Mapping[str, float] | None = None,
                floor_label: str = "random policy") -> list[Path]:
    """Draw one panel per entry of ``bands`` (panel -> line label -> band) and save it as PNG and SVG.

    ``floors`` draws a dashed reference line (e.g. a random policy's return) in the named panels."""
    import matplotlib

    matplotlib.use("Agg")  # files only; no display needed
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    labels = list(dict.fromkeys(label for lines in bands.values() for label in lines))
    colors = {label: plt.get_cmap("tab10")(i % 10) for i, label in enumerate(labels)}  # one color per line everywhere
    columns = min(len(bands), 3)
    rows = math.ceil(len(bands) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 3.9 * rows), squeeze=False)
    for ax, (panel, lines) in zip(axes.flat, bands.items()):
        for label, band in lines.items():
            ax.plot(band.steps, band.mean, color=colors[label], label=f"{label} (n={band.runs})", linewidth=1.6)
            ax.fill_between(band.steps, band.low, band.high, color=colors[label], alpha=0.2, linewidth=0)
        if floors and panel in floors:
            ax.axhline(floors[panel], color="grey", linestyle="--", linewidth=1, label=floor_label)
        ax.set_title(panel)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.xaxis.set_major_formatter(FuncFormatter(_format_steps))
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    for ax in axes.flat[len(bands):]:
        ax.set_visible(False)
    # wrapped: one panel is narrower than the title
    figure.suptitle(f"{title}: mean and {CONFIDENCE:.0%} CI over runs", wrap=True, fontsize="medium")
    figure.tight_layout()
    out_stem = Path(out_stem)
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [out_stem.parent / f"{out_stem.name}{suffix}" for suffix in (".png", ".svg")]  # names may hold dots
    for path in paths:
        figure.savefig(path, dpi=150)
    plt.close(figure)
    return paths


# ---------------------------------------------------------------- tables and verdicts


@dataclass
class FigureResult:
    """Everything one figure shows: bands per panel and line, final values per panel and line, verdicts."""

    bands: dict[str, dict[str, Band]]
    finals: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    verdicts: list[Verdict] = field(default_factory=list)
    not_judged: list[str] = field(default_factory=list)  # claims about lines that have no runs


def evaluate_figure(summaries: Sequence[RunSummary], spec: FigureSpec, test: str = "welch",
                    strict_claims: bool = False) -> FigureResult:
    """Group the runs as ``spec`` says, average their curves, and judge its claims on their final values.

    A claim about a line without runs is listed as not judged, or an error with ``strict_claims``
    (for claims a user typed, where it is most likely a typo)."""
    result = FigureResult({})
    for panel, panel_runs in group(summaries, spec.panel_by).items():
        lines = line_groups(panel_runs, spec, summaries)
        result.bands[panel] = {label: mean_band([r.curve(key) for r in runs], value_range=spec.value_range)
                               for label, (key, runs) in lines.items()}
        if spec.final is not None:
            result.finals[panel] = {label: [final_value(r, spec.final_key, spec.episodes) for r in runs]
                                    for label, (_, runs) in lines.items()}
    result.verdicts, result.not_judged = judge_claims(spec.claims, result.finals, test, strict_claims, DISPLAY_NAMES)
    return result


def markdown_report(result: FigureResult, spec: FigureSpec) -> str:
    """The final-value table (mean and CI over runs, each run's value) and the verdicts, as markdown."""
    if spec.final is None:
        return ""
    lines = [f"Final value: mean of `{spec.final_key}` over the last {spec.episodes} {FINAL_VALUES[spec.final].unit} of each run; "
             f"mean over runs +- {CONFIDENCE:.0%} t-interval.", "",
             "| panel | line | runs | final value | per run |", "|---|---|---|---|---|"]
    for panel, finals in result.finals.items():
        for label, values in finals.items():
            mean, half = mean_ci(values)
            per_run = ", ".join(f"{v:.2f}" for v in values)
            lines.append(f"| {panel} | {label} | {len(values)} | {mean:.2f} +- {half:.2f} | {per_run} |")
    if result.verdicts or result.not_judged:
        lines += ["", *(f"- {verdict}" for verdict in result.verdicts),
                  *(f"- not judged: {problem}" for problem in result.not_judged)]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- command line


def parse_pairs(items: Sequence[str], what: str) -> list[tuple[str, str]]:
    """``["env=simple_spread"]`` -> ``[("env", "simple_spread")]``, with an error naming a malformed item."""
    pairs = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise ValueError(f"bad {what} {item!r}: expected NAME=VALUE")
        pairs.append((name, value))
    return pairs


def figure_main(figure: str, argv: Sequence[str]) -> None:
    """``python -m cleanrl_marl.plots FIGURE ...``: draw the figure, print and write its table and verdicts."""
    preset = FIGURES[figure]
    parser = argparse.ArgumentParser(prog=f"python -m cleanrl_marl.plots {figure}", description=preset.title)
    parser.add_argument("--summaries", type=Path, nargs="+", default=[Path("benchmark") / "summaries" / figure],
                        help="folder(s) of the runs' CSV summaries (default benchmark/summaries/FIGURE)")
    parser.add_argument("--out", type=Path, default=Path("benchmark") / "figures",
                        help="folder of FIGURE.png, FIGURE.svg and FIGURE.md (default benchmark/figures)")
    parser.add_argument("--name", default=figure, help="file name of the outputs, without suffix")
    parser.add_argument("--title", default=preset.title, help="the figure's title (default: the preset's)")
    parser.add_argument("--keys", nargs="+", default=list(preset.keys), help="the curves' keys")
    parser.add_argument("--lines", nargs="*", default=list(preset.line_by), help="fields that make the lines")
    parser.add_argument("--panels", nargs="+", default=list(preset.panel_by), help="fields that make the panels")
    parser.add_argument("--final", choices=[*FINAL_VALUES, "none"], default=preset.final or "none",
                        help="final value from training episodes, evaluation episodes, or the last Q-bias checkpoints")
    parser.add_argument("--final-episodes", type=int, default=preset.final_episodes,
                        help="episodes (or checkpoints) a final value averages (default "
                             f"{ {name: final.points for name, final in FINAL_VALUES.items()} })")
    parser.add_argument("--claims", nargs="*", default=None,
                        help=f"claims A>B to judge on each panel (default {' '.join(preset.claims) or 'none'})")
    parser.add_argument("--test", choices=list(TESTS), default="welch", help="the test of each claim")
    parser.add_argument("--only", nargs="+", default=[], metavar="FIELD=VALUE",
                        help="keep only these runs (several values of a field: give it several times)")
    parser.add_argument("--exclude", nargs="+", default=[], metavar="FIELD=VALUE[,FIELD=VALUE...]",
                        help="leave out the runs that match every pair of one item, e.g. "
                             "experiment=scoring_stall,algorithm=m2atd3")
    parser.add_argument("--floor", nargs="+", default=[], metavar="PANEL=VALUE",
                        help="a dashed reference line in a panel, e.g. simple_spread=-75.9")
    parser.add_argument("--floor-label", default="random policy", help="the reference line's legend entry")
    parser.add_argument("--defaults", nargs="+", default=[], metavar="NAME=VALUE",
                        help="a grid argument's value for runs that did not set it (the script's default), "
                             "e.g. alpha=0.5 to add default M2ATD3 runs to Fig. 7's alpha=0.5 line")
    args = parser.parse_args(argv)
    only: dict[str, list[str]] = defaultdict(list)
    for name, value in parse_pairs(args.only, "--only"):
        only[name].append(value)
    floors = {panel: float(value) for panel, value in parse_pairs(args.floor, "--floor")}
    spec = FigureSpec(args.title, tuple(args.keys), preset.ylabel, tuple(args.panels), tuple(args.lines),
                      None if args.final == "none" else args.final, args.final_episodes,
                      tuple(preset.claims if args.claims is None else args.claims) if args.final != "none" else (),
                      preset.value_range)
    defaults = dict(parse_pairs(args.defaults, "--defaults"))
    exclude = [dict(parse_pairs(item.split(","), "--exclude")) for item in args.exclude]
    result = evaluate_figure(load_summaries(args.summaries, only, defaults, exclude), spec, args.test,
                             strict_claims=args.claims is not None)
    paths = draw_figure(result.bands, args.out / args.name, spec.title, spec.ylabel, floors=floors,
                        floor_label=args.floor_label)
    report = markdown_report(result, spec)
    if report:
        paths.append(args.out / f"{args.name}.md")
        paths[-1].write_text(report)
        print(report)
    print("wrote " + ", ".join(str(p) for p in paths))


def main(argv: Sequence[str] | None = None) -> None:
    """The command-line entry point: a figure's name, or ``summarize``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = [*FIGURES, "summarize"]
    if not argv or argv[0] not in commands:
        sys.exit(f"usage: python -m cleanrl_marl.plots {{{','.join(commands)}}} [options]  (--help after one)")
    try:
        if argv[0] == "summarize":
            summarize_main(argv[1:])
        else:
            figure_main(argv[0], argv[1:])
    except (ValueError, FileNotFoundError) as error:
        sys.exit(f"error: {error}")


if __name__ == "__main__":
    main()
