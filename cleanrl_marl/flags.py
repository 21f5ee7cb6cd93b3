"""How the command-line tools name a flag and suggest a close value; imports nothing of the package, so that
every module (the env layer, the opponents, the run checks, the parser) can use it."""

from __future__ import annotations

import difflib
from typing import Iterable


def close_match(value: str, valid: Iterable[str]) -> str:
    """`` (did you mean X?)`` for the valid value closest to ``value``, or nothing where none is close."""
    matches = difflib.get_close_matches(value, list(valid), n=1)
    return f" (did you mean {matches[0]}?)" if matches else ""


def flag_name(field: str) -> str:
    """The command-line flag of an ``Args`` field: ``batch_size`` -> ``--batch-size``."""
    return "--" + field.replace("_", "-")
