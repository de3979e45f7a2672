""""Did you mean" hints for misspelt names (options, commands, robots, solvers).

Closeness is :func:`difflib.get_close_matches` (Ratcliff/Obershelp similarity ≥ ``cutoff``),
compared case-insensitively; a word of three or more characters that is part of a choice
(``dls`` in ``pinocchio_dls``) also matches it. A hint names at most three candidates, closest
first.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def close_matches(word: str, choices: Iterable[str], cutoff: float = 0.6) -> list[str]:
    """Up to three of ``choices`` closest to ``word``, closest first (none for an exact one)."""
    by_key: dict[str, str] = {}
    for choice in choices:
        by_key.setdefault(str(choice).lower(), str(choice))
    key = word.lower()
    found = difflib.get_close_matches(key, list(by_key), n=3, cutoff=cutoff)
    if len(key.strip("-")) >= 3:
        found += [k for k in by_key if key in k and k not in found]
    return [by_key[k] for k in found if by_key[k] != word][:3]


def did_you_mean(word: str, choices: Iterable[str], cutoff: float = 0.6) -> str:
    """``" (did you mean 'x'?)"`` (or ``'x' or 'y'``) when some choice is close, else ``""``:
    to append to the part of a message that names ``word``."""
    found = close_matches(word, choices, cutoff)
    if not found:
        return ""
    names = [repr(f) for f in found]
    listed = names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"
    return f" (did you mean {listed}?)"
