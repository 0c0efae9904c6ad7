"""Text for the terminal: control characters escaped, counts agreeing with their noun.

Names, descriptions and paths come from user files; printed raw, an escape sequence in
one (``\\x1b]2;...``) would retitle or clear the terminal, or hide what follows.

>>> printable("robot\\x1b[2Jname\\n")
'robot\\\\x1b[2Jname\\n'

Counts in output agree with their noun:

>>> plural(1, "lamp"), plural(3, "lamp"), plural(2, "combination")
('1 lamp', '3 lamps', '2 combinations')
"""

from __future__ import annotations

import re

__all__ = ["plural", "printable"]

#: C0 controls but tab and newline, DEL, C1 controls, and the bidirectional overrides
#: (which reorder what follows on the screen).
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def printable(text: str) -> str:
    """``text`` with every control character but tab and newline written as an escape."""
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode(), text)


def plural(n: int, noun: str, nouns: str | None = None) -> str:
    """``n`` and the noun, singular for one (``nouns``: the plural when not ``noun + "s"``)."""
    return f"{n} {noun if n == 1 else (nouns or noun + 's')}"
