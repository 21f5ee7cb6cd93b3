"""Hints for typed names that are one character off: a tile code, sheet, rule or unit name typed
with a look-alike character (fullwidth R, Cyrillic P), an extra one or a missing one.

:func:`near_miss` is what the error messages of a scenario (from a workbook or from code) add
after "unknown ...".
"""

from __future__ import annotations

import unicodedata


def _describe(character: str) -> str:
    """``'x'``, or for a character that is not plain ASCII ``'Ｒ' (U+FF32 FULLWIDTH LATIN CAPITAL LETTER R)``."""
    if character.isascii() and character.isprintable():
        return repr(character)
    return f"{character!r} (U+{ord(character):04X} {unicodedata.name(character, 'unnamed')})"


def _looks_like(given: str, wanted: str) -> bool:
    """Whether one character passes for another: the same letter in another case or width
    (fullwidth Ｒ), or a letter of another script that is drawn alike (Cyrillic Р, В, Ѕ)."""
    return unicodedata.normalize("NFKC", given).upper() == wanted.upper() or _LOOKALIKES.get(given) == wanted.upper()


# Cyrillic and Greek capitals drawn like the Latin letters of the tile codes
_LOOKALIKES = {"\u0420": "P", "\u03a1": "P", "\u0412": "B", "\u0392": "B", "\u0405": "S", "\u0417": "S",
               "\u051c": "W", "\u0440": "P", "\u0455": "S", "\u0432": "B", "\u00b7": "."}


def near_miss(given: str, known) -> str:
    """``"; it looks like 'x' but ..."`` naming the one character by which ``given`` differs
    from a ``known`` name (another character, an extra one, a missing one), or "" if none is that close.

    One-character names (tile codes) count as near only for a look-alike character: any other
    single character differs from every code by one character.
    """
    # a look-alike character first ('ВB' is 'BB'), then an extra or missing one ('R\u200b' is 'R'), then any other
    swaps = []
    for name in known:
        if len(name) == len(given):
            diffs = [i for i, (a, b) in enumerate(zip(given, name)) if a != b]
            if len(diffs) == 1:
                i = diffs[0]
                alike = _looks_like(given[i], name[i])
                if alike or len(name) > 1:
                    swaps.append((not alike, name, i))
    swaps.sort(key=lambda swap: swap[0])

    def swapped(name: str, i: int) -> str:
        return f"; it looks like {name!r} but character {i + 1} is {_describe(given[i])}, not {_describe(name[i])}"

    if swaps and not swaps[0][0]:  # a look-alike character
        return swapped(*swaps[0][1:])
    for name in known:
        if len(given) == len(name) + 1:
            for i in range(len(given)):
                if given[:i] + given[i + 1:] == name:
                    return f"; it looks like {name!r} with an extra character {i + 1}, {_describe(given[i])}"
        elif len(given) + 1 == len(name) and len(given) > 1:
            for i in range(len(name)):
                if name[:i] + name[i + 1:] == given:
                    return f"; it looks like {name!r} without its character {i + 1}, {_describe(name[i])}"
    if swaps:  # any other character
        return swapped(*swaps[0][1:])
    return ""
