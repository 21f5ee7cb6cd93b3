"""Environment speed: tank scoring (3 tanks) and battle (3 v 3) against mpe2's simple_spread_v4.

Steps per second of ParallelEnv.step with observations built, random actions (drawn in
advance, so the sampler is not timed), no rendering; resets are included. Every env is run
in the same process, interleaved over many short rounds, and reported as a ratio to mpe2
(these machines are noisy, so only the ratios mean much). An env and the envs it is compared
with are timed back to back in each round (in turn first), so that a ratio pairs samples taken
under the same load.

    python benchmark/tank_speed.py [--seconds 0.15] [--rounds 24] [--profile scoring|battle] [--rule-costs]

``--reference DIR`` also times another version of the package in the same rounds (DIR is
its ``tank/tank`` folder, e.g. from ``git archive <commit> tank/tank | tar -x -C /tmp/old``)
and prints each tank env's rate as a ratio to that version's (each version reads its own
shipped workbooks).

``--rule-costs`` also times the shipped maps with their observation and shaping rules switched
off one by one (cumulatively, with ``Scenario.replace_rules``) and prints what each costs per
step in microseconds: where the step's time goes beyond the paper's game.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib
import pstats
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


REFERENCE = "mpe2 simple_spread_v4 (N=3)"
OLD = "old: "  # name prefix of the reference version's envs
# rows that the "x old" column compares with another row of the old version (the same rules)
SAME_GAME_AS = {"tank scoring, paper's rules": "tank scoring (3 tanks)",
                "tank battle, paper's rules (easy bot)": "tank battle (3 v 3 easy bot)"}


def tank_envs(package, scenarios: Path | None = None) -> dict:
    """The timed tank envs of ``package`` (the installed ``tank`` or an older copy whose shipped
    workbooks are in ``scenarios``: it reads its own, not the installed package's)."""
    scoring, battle = package.scoring_v0, package.battle_v0
    maps = {} if scenarios is None else {
        "scoring": {"scenario": scenarios / "scoring.xlsx"}, "battle": {"scenario": scenarios / "battle.xlsx"}}
    envs = {
        "tank scoring (3 tanks)": lambda: scoring.parallel_env(**maps.get("scoring", {})),
        "tank battle (3 v 3 easy bot)": lambda: battle.parallel_env(bot_difficulty="easy", **maps.get("battle", {})),
        "tank battle (3 v 3 hard bot)": lambda: battle.parallel_env(bot_difficulty="hard", **maps.get("battle", {})),
        "tank battle (3 v 3 both teams agents)": lambda: battle.parallel_env(
            controlled_teams=("red", "blue"), **maps.get("battle", {})),
    }
    shipped = Path(str(package.__file__)).parent / "scenarios"
    if scenarios is None and (shipped / "scoring_paper.xlsx").is_file():  # the maps without the navigation rules
        envs["tank scoring, paper's rules"] = lambda: scoring.parallel_env(scenario=shipped / "scoring_paper.xlsx")
    if scenarios is None and (shipped / "battle_paper.xlsx").is_file():
        envs["tank battle, paper's rules (easy bot)"] = lambda: battle.parallel_env(
            scenario=shipped / "battle_paper.xlsx")
    return envs


# per map: (its row's name, workbook, env arguments, then one row per rule switched off, cumulatively:
# (row name, rule, value))
RULE_MAPS = [
    ("scoring.xlsx", "scoring", {}, [("without observe_stall", "observe_stall", False),
                                     ("and without the status slot", "observe_status", False)]),
    ("battle.xlsx, easy bot", "battle", {}, [("without observe_lines", "observe_lines", False),
                                             ("and without the status slot", "observe_status", False),
                                             ("and without reward_base_distance", "reward_base_distance", 0.0)]),
    ("battle.xlsx, both teams agents", "battle", {"controlled_teams": ("red", "blue")},
     [("without observe_lines", "observe_lines", False),
      ("and without the status slot", "observe_status", False),
      ("and without reward_base_distance", "reward_base_distance", 0.0)]),
]


def rule_steps() -> list[tuple[str, str, dict, dict]]:
    """The --rule-costs rows: (name, workbook, env arguments, rules switched off so far), each row of a map
    switching one more rule off."""
    steps = []
    for title, task, options, switches in RULE_MAPS:
        off: dict = {}
        steps.append((title, task, options, dict(off)))
        for name, rule, value in switches:
            off[rule] = value
            steps.append((f"  {name}", task, options, dict(off)))
    return steps


RULE_STEPS = rule_steps()
RULES_PREFIX = "rules: "  # name prefix of the --rule-costs envs


def rule_cost_envs() -> dict:
    """The --rule-costs envs: the shipped scoring and battle maps with rules switched off (RULE_STEPS)."""
    import tank
    from tank.env import shipped_scenario
    from tank.workbook import load_scenario

    envs = {}
    for row, (_, task, kwargs, off) in enumerate(RULE_STEPS):
        module = tank.scoring_v0 if task == "scoring" else tank.battle_v0
        scenario = load_scenario(shipped_scenario(f"{task}.xlsx")).replace_rules(**off)
        envs[f"{RULES_PREFIX}{row}"] = lambda module=module, scenario=scenario, kwargs=kwargs: module.parallel_env(
            scenario=scenario, **kwargs)
    return envs


def import_reference(folder: Path):
    """Import the tank package in ``folder`` under the name ``tank_reference`` (its imports are relative)."""
    if not (folder / "__init__.py").is_file():
        raise SystemExit(f"--reference {folder}: not a package folder (no __init__.py); give its tank/tank folder")
    parent = Path(tempfile.mkdtemp(prefix="tank_reference_"))
    shutil.copytree(folder, parent / "tank_reference")
    sys.path.insert(0, str(parent))
    return importlib.import_module("tank_reference")


def make_envs(reference: Path | None = None, rule_costs: bool = False) -> dict:
    from mpe2 import simple_spread_v4

    import tank

    envs = {REFERENCE: lambda: simple_spread_v4.parallel_env(N=3, continuous_actions=True)}
    envs.update(tank_envs(tank))
    if reference is not None:
        old = tank_envs(import_reference(reference), scenarios=reference / "scenarios")
        envs.update({OLD + name: make for name, make in old.items()})
    if rule_costs:
        envs.update(rule_cost_envs())
    return envs


def steps_per_second(env, seconds: float, seed: int = 0) -> float:
    """Run random play for about ``seconds`` and return env steps per second."""
    rng = np.random.default_rng(seed)
    space = env.action_space(env.possible_agents[0])
    table = rng.uniform(space.low, space.high, (4096, len(env.possible_agents), *space.shape)).astype(space.dtype)
    agent_slot = {agent: k for k, agent in enumerate(env.possible_agents)}
    env.reset(seed=seed)
    steps, start = 0, time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(200):
            if not env.agents:
                env.reset()
            row = table[steps % len(table)]
            env.step({agent: row[agent_slot[agent]] for agent in env.agents})
            steps += 1
        if time.perf_counter() >= deadline:
            return steps / (time.perf_counter() - start)


def timing_groups(names: list[str]) -> list[list[str]]:
    """``names`` in groups that are timed back to back: each old env with the new envs compared to it, the
    --rule-costs rows of one map together, every other env alone."""
    groups: dict[str, list[str]] = {}
    for name in names:
        if name.startswith(OLD):
            key = name[len(OLD):]
        elif name.startswith(RULES_PREFIX):
            _, task, options, _ = RULE_STEPS[int(name[len(RULES_PREFIX):])]
            key = f"{RULES_PREFIX}{task} {options}"  # the rows of one map and env options differ in rules only
        else:
            key = SAME_GAME_AS.get(name, name)
        groups.setdefault(key, []).append(name)
    return list(groups.values())


def median_ratio(values: list[float], references: list[float]) -> float:
    """Median over rounds of ``values[k] / references[k]``."""
    return statistics.median(v / r for v, r in zip(values, references))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=0.15, help="seconds per env per round")
    parser.add_argument("--rounds", type=int, default=24, help="interleaved rounds (medians are reported)")
    parser.add_argument("--profile", choices=["scoring", "battle"],
                        help="also print a cProfile of this task's steps (at least 1 s of them)")
    parser.add_argument("--reference", type=Path, metavar="DIR",
                        help="an older tank/tank folder to time beside the installed package")
    parser.add_argument("--rule-costs", action="store_true",
                        help="also time the shipped maps with their new rules switched off one by one")
    args = parser.parse_args()

    factories = make_envs(args.reference, args.rule_costs)
    envs = {name: make() for name, make in factories.items()}
    rates: dict[str, list[float]] = {name: [] for name in envs}
    groups = timing_groups(list(envs))
    for round_number in range(args.rounds):  # short interleaved rounds: load changes hit every env alike
        for group in groups:
            for name in group if round_number % 2 == 0 else group[::-1]:
                rates[name].append(steps_per_second(envs[name], args.seconds))
    old_column = f" {'x old':>8s}" if args.reference else ""
    print(f"{'environment':45s} {'steps/s':>10s} {'x mpe2':>8s}{old_column}   (median over {args.rounds} rounds; "
          "ratios per round)")
    for name, values in rates.items():
        if name.startswith(RULES_PREFIX):
            continue
        line = f"{name:45s} {statistics.median(values):10.0f} {median_ratio(values, rates[REFERENCE]):8.2f}"
        old_name = OLD + SAME_GAME_AS.get(name, name)
        if old_name in rates:
            line += f" {median_ratio(values, rates[old_name]):8.2f}"
        print(line)

    if args.rule_costs:
        print(f"\n{'rules switched off, one more each row':45s} {'us/step':>10s} {'saves':>8s}   (medians over "
              f"{args.rounds} rounds)")
        previous = None
        for row, (name, _, _, off) in enumerate(RULE_STEPS):
            micros = 1e6 / statistics.median(rates[f"{RULES_PREFIX}{row}"])
            saved = f"{previous - micros:8.1f}" if off else ""  # a map's first row: all its rules on
            print(f"{name:45s} {micros:10.1f} {saved}")
            previous = micros
    if args.profile:
        name = "tank scoring (3 tanks)" if args.profile == "scoring" else "tank battle (3 v 3 easy bot)"
        env = factories[name]()  # made before the profiler starts: loading the workbook is not a step
        profiler = cProfile.Profile()
        profiler.enable()
        steps_per_second(env, max(args.seconds, 1.0))
        profiler.disable()
        pstats.Stats(profiler).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
