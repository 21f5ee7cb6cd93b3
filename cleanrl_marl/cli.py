"""The command line of the algorithm scripts: their ``Args`` from ``sys.argv``, every value checked.

    args = parse_args(Args, "matd3", positive=("policy_frequency",), non_negative=("policy_noise", "noise_clip"))

- ``--env`` picks the starting defaults (:func:`cleanrl_marl.envs.env_defaults`); other flags still win.
  ``--help`` says which env's defaults it shows and which flags the other envs change.
- A bad value is one line on stderr and exit status 2, as argparse's errors, with no traceback:
  ``error: --env: unknown env id 'tank_scorin' (did you mean tank_scoring?); valid: simple_spread, ...``.
  Every value is checked before anything is made: the choices and the applicability of a flag here,
  the ranges in :func:`cleanrl_marl.training.check_args`, ``--opponent``'s grammar in
  :mod:`cleanrl_marl.opponents`, and what a flag names outside the registry (an env module, a scenario
  workbook, a folder of checkpoints) by making one env copy from it, so that the script's own
  ``make_env`` fails on no flag; the recorded games of ``--demonstrations`` are read and checked against that env.

A value of the wrong type (``--seed abc``) is tyro's to report: it names the flag and the value.
Other commands use :func:`one_line_errors` for the same format (``error: <flag or file>: <what is wrong>``).
"""

from __future__ import annotations

import dataclasses
import sys
from contextlib import contextmanager
from typing import Any, Iterable, Iterator, NoReturn, Sequence, TypeVar

import tyro

from cleanrl_marl.checkpoints import run_env_options
from cleanrl_marl.envs import MPE_BACKENDS, REGISTRY, REWARD_MODES, env_defaults, env_flag, env_spec, make_env
from cleanrl_marl.flags import close_match, flag_name

USAGE_ERROR = 2  # argparse's exit status for a bad command line
ArgsT = TypeVar("ArgsT")


def fail(message: str) -> NoReturn:
    """Print ``error: message`` as one line on stderr and exit with status 2."""
    print("error: " + " ".join(message.split()), file=sys.stderr)
    raise SystemExit(USAGE_ERROR)


@contextmanager
def one_line_errors(flag: str | None = None) -> Iterator[None]:
    """Turn a ``ValueError`` or ``OSError`` raised inside into :func:`fail`'s one line, prefixed with ``flag``
    (``--scenario: ...``) unless the message names it first."""
    try:
        yield
    except (ValueError, OSError) as error:
        message = str(error)
        fail(message if flag is None or message.startswith(flag) else f"{flag}: {message}")


def check_choice(flag: str, value: str | None, valid: Sequence[str]) -> None:
    """:func:`fail` unless ``value`` (None: the flag not given) is one of ``valid``."""
    if value is not None and value not in valid:
        fail(f"{flag}: unknown value {value!r}{close_match(value, valid)}; valid: {', '.join(valid)}")


def check_env_id(env_id: str) -> None:
    """:func:`fail` for an ``--env`` that is neither a registered id nor a module path."""
    try:
        env_spec(env_id)
    except ValueError:
        fail(f"--env: unknown env id {env_id!r}{close_match(env_id, REGISTRY)}; valid: {', '.join(REGISTRY)}, "
             "or a PettingZoo module path (package.module, e.g. mpe2.simple_push_v3)")


def defaults_description(args_class: type, algorithm: str, env_id: str, given: bool) -> str:
    """The help's description: the script's own first line, which env's defaults the help shows, and which
    flags each other registered env changes (:func:`cleanrl_marl.envs.env_defaults`)."""

    def defaults(env: str) -> dict[str, Any]:
        instance = args_class(**env_defaults(env, algorithm))
        return {field.name: getattr(instance, field.name) for field in dataclasses.fields(instance)}

    shown = defaults(env_id)
    changed_by: dict[str, list[str]] = {}  # flag -> the envs that change its default
    for other in REGISTRY:
        for name, value in defaults(other).items():
            if value != shown[name]:
                changed_by.setdefault(flag_name(name), []).append(other)
    groups: dict[tuple[str, ...], list[str]] = {}  # the same envs -> the flags they change
    for flag, envs in changed_by.items():
        groups.setdefault(tuple(envs), []).append(flag)
    script_doc = (sys.modules[args_class.__module__].__doc__ or "").strip().split("\n\n")[0]
    text = f"{script_doc}\n\nDefaults shown are for --env {env_id}{'' if given else ' (the default env)'}"
    if not groups:
        return text + "; every registered env uses them."
    changes = "; ".join(f"{', '.join(flags)} ({', '.join(envs)})" for envs, flags in groups.items())
    example = next(iter(groups))[0]
    return text + f"; another env's show with its --env, e.g. `--env {example} --help`. Other envs change: {changes}."


def check_env_flags(args: Any) -> None:
    """:func:`fail` for a choice flag out of its choices, or a flag the env cannot use."""
    check_choice("--mpe-backend", args.mpe_backend, MPE_BACKENDS)
    check_choice("--reward-mode", args.reward_mode, REWARD_MODES)
    spec = env_spec(args.env)
    for flag, value, applies, lacks in (("--scenario", args.scenario, "scenario_files", "takes no scenario workbook"),
                                        ("--opponent", args.opponent, "opponents", "has no opponent team")):
        if value is not None and not getattr(spec, applies):
            takers = [env for env, other in REGISTRY.items() if getattr(other, applies)]
            fail(f"{flag}: env {args.env!r} {lacks}; {flag} is for {', '.join(takers)}")


def check_named_files(args: Any) -> None:
    """Make one env copy, with the options the script's envs get, from each thing a flag names outside the registry
    (an env module, the ``--scenario`` workbook, the folders of ``--opponent``): a problem there is :func:`fail`'s
    line, naming the flag, before the run starts."""
    options = run_env_options(vars(args))
    probes: dict[str, dict[str, Any]] = {}  # by the flag blamed; each adds its flag's value to the one before
    if args.env not in REGISTRY:
        probes["--env"] = {**options, "scenario": None, "opponent": None}
    if args.scenario is not None:
        probes["--scenario"] = {**options, "opponent": None}
    if args.opponent is not None:
        # pool:self is the run's own folder, read once its stage begins (never the first): no probe reads it
        probes["--opponent"] = {**options, "own_checkpoints": "runs/this-run/checkpoints"}
    for flag, probe_options in probes.items():
        with one_line_errors(flag):
            make_env(args.env, 1, **probe_options).close()
    if getattr(args, "demonstrations", None) is not None:
        check_demonstrations(args, {**options, "opponent": None})


def check_demonstrations(args: Any, options: dict[str, Any]) -> None:
    """:func:`fail`, naming ``--demonstrations`` and the file, unless the flag's folder holds recorded games that all
    fit the run (:func:`cleanrl_marl.demonstrations.read_demonstrations`), read with one env copy made with ``options``."""
    from cleanrl_marl.demonstrations import FLAG, check_room, read_demonstrations  # torch and tank: only when asked
    from cleanrl_marl.buffers import whole_steps

    with one_line_errors(FLAG):
        envs = make_env(args.env, 1, **options)
        try:
            transitions = read_demonstrations(args.demonstrations, envs, args.env, args.scenario,
                                              env_spec(args.env).applies_action_mask(args.action_mask))
        finally:
            envs.close()
        check_room(len(transitions.obs), whole_steps(args.buffer_size, args.num_envs), args.num_envs)


def parse_args(args_class: type[ArgsT], algorithm: str, argv: Sequence[str] | None = None, *,
               positive: Iterable[str] = (), non_negative: Iterable[str] = (), unit: Iterable[str] = ()) -> ArgsT:
    """The script's ``Args`` from ``argv`` (default ``sys.argv[1:]``), starting from the defaults of the
    ``--env`` given for the script ``algorithm``; every value checked, a bad one a one-line error (the ranges:
    :func:`cleanrl_marl.training.check_args`'s, with the algorithm's own ``positive``, ``non_negative`` and
    ``unit`` fields)."""
    # here, not at the top: training imports this module (flag_name)
    from cleanrl_marl.training import check_args

    argv = list(sys.argv[1:] if argv is None else argv)
    env_id = env_flag(argv)
    if env_id is not None:  # before tyro: `--env tank_scorin --help` would show another env's defaults
        check_env_id(env_id)
    default = args_class(**env_defaults(env_id, algorithm))
    description = defaults_description(args_class, algorithm, env_id or default.env, env_id is not None)
    args = tyro.cli(args_class, args=argv, default=default, description=description)
    check_env_flags(args)
    with one_line_errors():  # check_args' messages name the flag
        check_args(args, positive, non_negative, unit)
    check_named_files(args)
    return args
