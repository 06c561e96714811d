"""The token level of Cassandra's ``.pomdp`` format: tokens with their line numbers, name lists,
index specifications (``*``, a name or a number, several) and the matrix keywords; every error
names the file and the line (used by ``planning.formats.cassandra``)."""

from __future__ import annotations

import re

import numpy as np

from nvp.errors import ModelFileError
from nvp.typing import FloatArray

KEYWORDS = {"discount", "values", "states", "actions", "observations", "start", "T", "O", "R"}
_TOKEN = re.compile(r":|[^\s:]+")


class Tokens:
    """The tokens of some lines of the file (``:`` and runs of other non-blank characters)."""

    def __init__(self, lines: list[tuple[int, str]], path: str | None) -> None:
        self.path = path
        self.words: list[str] = []
        self.lines: list[int] = []
        for lineno, line in lines:
            found = _TOKEN.findall(line)
            self.words += found
            self.lines += [lineno] * len(found)
        self.i = 0

    def error(self, msg: str, line: int | None = None) -> ModelFileError:
        return ModelFileError(msg, self.path, self.line() if line is None else line)

    def peek(self, k: int = 0) -> str | None:
        j = self.i + k
        return self.words[j] if j < len(self.words) else None

    def line(self) -> int:
        return self.lines[min(self.i, len(self.lines) - 1)] if self.lines else 1

    def exhausted(self) -> bool:
        return self.i >= len(self.words)

    def next(self, what: str = "a value") -> str:
        if self.i >= len(self.words):
            raise self.error(f"unexpected end of file, expected {what}")
        tok = self.words[self.i]
        self.i += 1
        return tok

    def expect_colon(self) -> None:
        tok = self.next("':'")
        if tok != ":":
            self.i -= 1
            raise self.error(f"expected ':' but found {tok!r}")

    def at_entry_start(self) -> bool:
        tok = self.peek()
        return tok is None or (
            tok in KEYWORDS and (self.peek(1) == ":" or (tok == "start" and self.peek(1) in ("include", "exclude")))
        )

    def number(self) -> float:
        tok = self.next("a number")
        try:
            v = float(tok)
        except ValueError:
            self.i -= 1
            raise self.error(f"expected a number but found {tok!r}") from None
        if not np.isfinite(v):
            self.i -= 1
            raise self.error(f"number {tok!r} is not finite")
        return v

    def numbers(self, n: int, what: str, line: int | None = None) -> FloatArray:
        """n numbers; too few before the next entry is an error at the entry's line."""
        chunk = self.words[self.i : self.i + n]
        if len(chunk) == n and ":" not in chunk:  # fast path: n numbers in a row, none an entry's start
            try:
                out = np.array(chunk, dtype=float)
            except ValueError:
                pass
            else:
                if np.all(np.isfinite(out)):
                    self.i += n
                    return out
        out = np.empty(n)  # the slow path finds the token that is wrong and says so
        for k in range(n):
            if self.at_entry_start():
                raise self.error(f"{what}: expected {n} numbers, found only {k}", line)
            out[k] = self.number()
        return out


def read_names(tok: Tokens, what: str) -> list[str]:
    tok.expect_colon()
    first = tok.peek()
    if first is None or tok.at_entry_start():
        raise tok.error(f"'{what}:' needs a count or a list of names")
    if re.fullmatch(r"\d+", first):
        tok.next()
        if tok.at_entry_start():
            n = int(first)
            if n < 1:
                raise tok.error(f"'{what}:' count must be >= 1")
            return [str(i) for i in range(n)]
        tok.i -= 1
    names = []
    while not tok.at_entry_start():
        names.append(tok.next())
    if len(set(names)) != len(names):
        raise tok.error(f"duplicate names in '{what}:'")
    return names


def read_spec(tok: Tokens, names: list[str], what: str) -> list[int]:
    t = tok.next(f"a {what}")
    if t == "*":
        return list(range(len(names)))
    if t in names:
        return [names.index(t)]
    if re.fullmatch(r"\d+", t) and int(t) < len(names):
        return [int(t)]
    tok.i -= 1
    raise tok.error(f"unknown {what} {t!r}; known: {' '.join(names[:20])}{' …' if len(names) > 20 else ''}")


def matrix_keyword(tok: Tokens) -> str | None:
    if tok.peek() in ("identity", "uniform") and not tok.at_entry_start():
        return tok.next()
    return None
