"""Reader for Cassandra's ``.pomdp`` file format, into a flat POMDP (→ :class:`Momdp`).

Supported (the forms of the standard problems): ``discount:``, ``values: reward|cost``,
``states:`` / ``actions:`` / ``observations:`` as a count or a list of names, ``start:``
as a distribution, ``uniform``, a state (name or number), ``start include:`` /
``start exclude:``; ``T``, ``O`` and ``R`` entries in single-entry, row and full-matrix
form, with ``*`` wildcards, ``identity`` and ``uniform``; ``#`` comments. Later entries
overwrite earlier ones, as in Cassandra's parser. A malformed file raises
:class:`~nvp.errors.ModelFileError` naming the file and the line.

Rewards: a file with ``values: cost`` is read into rewards = −costs; :attr:`FlatPomdp.value_sign`
(−1) lets callers report values back in costs.

Speed: lines that hold one whole single entry (``T: a : s : s' p`` and the like, the form large
files such as Tag use) are matched by one regular expression and written into the arrays in
batches with numpy (the last entry for an index wins, as in file order); everything else, and any
such line with an unknown name or a bad number, goes through the token reader, which says what is
wrong and where. Rows and matrices of numbers are converted in one numpy call.

The writer (:func:`planning.formats.flat.pomdp_text` / ``write_pomdp``) lives beside the flat
POMDP it writes, in ``planning.formats.flat``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TypeAlias

import numpy as np

from nvp.errors import ModelFileError
from nvp.typing import FloatArray, IntArray
from planning.formats.cassandra_tokens import Tokens, matrix_keyword, read_names, read_spec
from planning.formats.flat import FlatPomdp

# A whole single-entry line: ``T: a : s : s' p``, ``O: a : s' : z p`` or ``R: a : s : s' : z r``.
_SINGLE = re.compile(r"\s*([TOR])\s*:\s*([^\s:]+)\s*:\s*([^\s:]+)\s*:\s*([^\s:]+)(?:\s*:\s*([^\s:]+))?\s+([^\s:]+)\s*")
_FULL_R_LIMIT = 20_000_000
_SUM_TOL = 1e-4

# An R entry as read: actions, start states, end states (None: all), observations (None: all), values.
_REntry: TypeAlias = tuple[list[int], list[int], list[int] | None, list[int] | None, FloatArray]


@dataclass
class _Batch:
    """Single-entry lines of one kind (T, O or R) waiting to be written together, in file order."""

    a: list[int]
    s: list[int]
    e: list[int]
    v: list[float]
    line: list[int]


def _last(*keys: IntArray, shape: tuple[int, ...]) -> IntArray:
    """Indices of the last occurrence of each distinct index tuple (later entries overwrite)."""
    flat = np.ravel_multi_index(keys, shape)
    _, first_from_end = np.unique(flat[::-1], return_index=True)
    last: IntArray = len(flat) - 1 - first_from_end
    return last


def _index(names: list[str]) -> dict[str, int]:
    """Word → index as :func:`read_spec` reads it (``*`` → −1, a name, or a number below the count)."""
    index = {str(k): k for k in range(len(names))}
    index.update({name: k for k, name in enumerate(names)})
    index["*"] = -1
    return index


class _Parser:
    """The parser: lines of whole single entries are read in batches (numpy), the rest by tokens."""

    def __init__(self, text: str, path: str | None) -> None:
        self.path = path
        self.lines = [line.split("#", 1)[0] for line in text.splitlines()]
        self.last_line = next((k + 1 for k in range(len(self.lines) - 1, -1, -1) if self.lines[k].strip()), 1)
        self.tok = Tokens([], path)
        self.discount: float | None = None
        self.sign = 1.0
        self.S: list[str] = []
        self.A: list[str] = []
        self.Z: list[str] = []
        self.start_spec: tuple[str, list[tuple[str, int]], int] | None = None  # (mode, (word, line)s, line)

    def _chunks(self) -> list[tuple[bool, list[tuple[int, str]]]]:
        """Runs of consecutive lines: (True, single-entry lines) or (False, other lines), blank lines dropped."""
        chunks: list[tuple[bool, list[tuple[int, str]]]] = []
        for lineno, line in enumerate(self.lines, start=1):
            if not line or line.isspace():
                continue
            single = line.lstrip()[:1] in ("T", "O", "R") and _SINGLE.fullmatch(line) is not None
            if not chunks or chunks[-1][0] != single:
                chunks.append((single, []))
            chunks[-1][1].append((lineno, line))
        return chunks

    def parse(self) -> FlatPomdp:
        chunks = self._chunks()
        start = 0
        if chunks and not chunks[0][0]:
            self.tok = Tokens(chunks[0][1], self.path)
            start = 1
        tok = self.tok
        while tok.peek() is not None and tok.peek() not in ("T", "O", "R"):
            self._preamble()
        if tok.exhausted() and start < len(chunks):  # the preamble ends where the first single entry starts
            tok = self.tok = Tokens([chunks[start][1][0]], self.path)
        if self.discount is None:
            raise tok.error("missing 'discount:' in the preamble")
        for what, names in (("states", self.S), ("actions", self.A), ("observations", self.Z)):
            if not names:
                raise tok.error(f"missing '{what}:' in the preamble")
        nS, nA, nZ = len(self.S), len(self.A), len(self.Z)
        self.T = np.zeros((nA, nS, nS))
        self.O = np.zeros((nA, nS, nZ))
        self.T_line = np.zeros((nA, nS), dtype=np.int64)
        self.O_line = np.zeros((nA, nS), dtype=np.int64)
        self.R_sa = np.zeros((nA, nS))
        self.R_full: FloatArray | None = None
        self.R_entries: list[_REntry | _Batch] = []
        self.index = {what: _index(names) for what, names in (("S", self.S), ("A", self.A), ("Z", self.Z))}
        self.batches = {kind: _Batch([], [], [], [], []) for kind in "TOR"}
        if start == 1:
            self._entries()
        for single, lines in chunks[start:]:
            if single:
                for lineno, line in lines:
                    self._single(lineno, line)
            else:
                self._flush()
                self.tok = Tokens(lines, self.path)
                self._entries()
        self._flush()
        self._check(self.T, self.T_line, "T", "start state")
        self._check(self.O, self.O_line, "O", "end state")
        reward = self._expected_reward()
        return FlatPomdp(
            tuple(self.S),
            tuple(self.A),
            tuple(self.Z),
            self.T,
            self.O,
            self.sign * reward,
            self.discount,
            self._start(),
            self.sign,
        )

    def _entries(self) -> None:
        """T, O and R entries from the tokens to their end."""
        tok = self.tok
        while tok.peek() is not None:
            kind = tok.next()
            if kind not in ("T", "O", "R") or tok.peek() != ":":
                tok.i -= 1
                raise tok.error(f"expected a T:, O: or R: entry but found {kind!r}")
            tok.expect_colon()
            {"T": self._t, "O": self._o, "R": self._r}[kind]()

    # -- single-entry lines, in batches -----------------------------------------------------
    def _single(self, lineno: int, line: str) -> None:
        """One whole single-entry line: batched, applied at once, or (anything unusual) read by tokens."""
        m = _SINGLE.fullmatch(line)
        assert m is not None  # _chunks put only matching lines here
        kind, a_w, s_w, e_w, z_w, v_w = m.groups()
        if (kind == "R") != (z_w is not None):  # an R row, or a malformed T/O: the token reader decides
            return self._by_tokens(lineno, line)
        second = self.index["S"]
        third = self.index["Z"] if kind == "O" else self.index["S"]
        a, s, e = self.index["A"].get(a_w), second.get(s_w), third.get(e_w)
        z = self.index["Z"].get(z_w) if z_w is not None else -1
        try:
            v = float(v_w)
        except ValueError:
            return self._by_tokens(lineno, line)
        if a is None or s is None or e is None or z is None or not np.isfinite(v):
            return self._by_tokens(lineno, line)
        if kind == "R" and (e != -1 or z != -1 or a == -1 or s == -1):
            # R depending on s' or z, or with a wildcard: the general R store (in file order)
            self._flush("R")
            ee = None if e == -1 else [e]
            zz = None if z == -1 else [z]
            acts = list(range(len(self.A))) if a == -1 else [a]
            ss = list(range(len(self.S))) if s == -1 else [s]
            self._r_store(acts, ss, ee, zz, np.array([[v]]), lineno)
            return None
        if kind != "R" and -1 in (a, s, e):  # a wildcard: written now, after what came before it
            self._flush(kind)
            mat, lines = (self.T, self.T_line) if kind == "T" else (self.O, self.O_line)
            acts, ss, ee = ([k] if k != -1 else list(range(n)) for k, n in zip((a, s, e), mat.shape))
            mat[np.ix_(acts, ss, ee)] = v
            lines[np.ix_(acts, ss)] = lineno
            return None
        b = self.batches[kind]  # (R: a : s : * : * r, one per (a, s); its e is unused)
        b.a.append(a)
        b.s.append(s)
        b.e.append(e)
        b.v.append(v)
        b.line.append(lineno)
        return None

    def _by_tokens(self, lineno: int, line: str) -> None:
        self._flush()
        self.tok = Tokens([(lineno, line)], self.path)
        self._entries()

    def _flush(self, kinds: str = "TOR") -> None:
        """Writes the waiting single entries of ``kinds``; the last entry for an index wins."""
        nA, nS = len(self.A), len(self.S)
        for kind in kinds:
            b = self.batches[kind]
            if not b.v:
                continue
            a, s, e = (np.array(x, dtype=np.int64) for x in (b.a, b.s, b.e))
            v, line = np.array(b.v), np.array(b.line, dtype=np.int64)
            self.batches[kind] = _Batch([], [], [], [], [])
            if kind == "R":
                last = _last(a, s, shape=(nA, nS))
                done = _Batch(a[last].tolist(), s[last].tolist(), [], v[last].tolist(), [])
                if self.R_full is None:
                    self.R_sa[a[last], s[last]] = v[last]
                    self.R_entries.append(done)
                else:
                    self._r_batch(self.R_full, done)
                continue
            mat, lines = (self.T, self.T_line) if kind == "T" else (self.O, self.O_line)
            last = _last(a, s, e, shape=mat.shape)
            mat[a[last], s[last], e[last]] = v[last]
            rows = _last(a, s, shape=lines.shape)
            lines[a[rows], s[rows]] = line[rows]

    # -- preamble -------------------------------------------------------------------------
    def _preamble(self) -> None:
        tok = self.tok
        line = tok.line()
        kw = tok.next()
        if kw == "discount":
            tok.expect_colon()
            self.discount = tok.number()
            if not 0.0 < self.discount < 1.0:
                raise tok.error(f"discount must be in (0, 1) for this solver, got {self.discount}", line)
        elif kw == "values":
            tok.expect_colon()
            v = tok.next("reward or cost")
            if v not in ("reward", "cost"):
                raise tok.error(f"'values:' must be reward or cost, got {v!r}", line)
            self.sign = 1.0 if v == "reward" else -1.0
        elif kw in ("states", "actions", "observations"):
            names = read_names(tok, kw)
            setattr(self, {"states": "S", "actions": "A", "observations": "Z"}[kw], names)
        elif kw == "start":
            mode = "dist"
            if tok.peek() in ("include", "exclude"):
                mode = tok.next()
            tok.expect_colon()
            vals = []
            while not tok.at_entry_start():
                vals.append((tok.next(), tok.line()))
            if not vals:
                raise tok.error("'start:' needs a distribution, 'uniform' or a state", line)
            self.start_spec = (mode, vals, line)
        else:
            tok.i -= 1
            raise tok.error(
                f"unknown preamble item {kw!r} (expected discount, values, states, actions, observations or start)"
            )

    def _start(self) -> FloatArray:
        nS = len(self.S)
        if self.start_spec is None:
            return np.full(nS, 1.0 / nS)
        mode, vals, line = self.start_spec
        words = [v for v, _ in vals]

        def index(w: str) -> int:
            if w in self.S:
                return self.S.index(w)
            if re.fullmatch(r"\d+", w) and int(w) < nS:
                return int(w)
            raise ModelFileError(f"'start': unknown state {w!r}", self.path, line)

        if mode in ("include", "exclude"):
            sel = np.zeros(nS, bool)
            for w in words:
                sel[index(w)] = True
            if mode == "exclude":
                sel = ~sel
            if not sel.any():
                raise ModelFileError("'start exclude:' leaves no state", self.path, line)
            dist: FloatArray = sel / sel.sum()  # annotated here: mypy 2.5 types the quotient as Any
            return dist
        if words == ["uniform"]:
            return np.full(nS, 1.0 / nS)
        if len(words) == 1 and nS > 1:
            p = np.zeros(nS)
            p[index(words[0])] = 1.0
            return p
        if len(words) != nS:
            raise ModelFileError(f"'start:' has {len(words)} values for {nS} states", self.path, line)
        try:
            p = np.array([float(w) for w in words])
        except ValueError:
            raise ModelFileError("'start:' distribution holds a non-number", self.path, line) from None
        if np.any(p < 0) or abs(p.sum() - 1.0) > _SUM_TOL:
            raise ModelFileError(
                f"'start:' distribution must be >= 0 and sum to 1 (sums to {p.sum():.6g})", self.path, line
            )
        return np.asarray(p / p.sum(), dtype=float)

    # -- entries --------------------------------------------------------------------------
    def _t(self) -> None:
        tok, nS = self.tok, len(self.S)
        line = tok.line()
        acts = read_spec(tok, self.A, "action")
        if tok.peek() == ":":
            tok.expect_colon()
            ss = read_spec(tok, self.S, "state")
            if tok.peek() == ":":
                tok.expect_colon()
                ee = read_spec(tok, self.S, "state")
                v = tok.number()
                for a in acts:
                    self.T[np.ix_([a], ss, ee)] = v
                    self.T_line[a, ss] = line
                return
            kw = matrix_keyword(tok)
            if kw == "identity":
                raise tok.error("'identity' is a matrix form; a T row needs numbers or 'uniform'", line)
            row = np.full(nS, 1.0 / nS) if kw == "uniform" else tok.numbers(nS, "T row", line)
            for a in acts:
                self.T[a, ss] = row
                self.T_line[a, ss] = line
            return
        kw = matrix_keyword(tok)
        mat = (
            np.eye(nS)
            if kw == "identity"
            else np.full((nS, nS), 1.0 / nS)
            if kw == "uniform"
            else tok.numbers(nS * nS, "T matrix", line).reshape(nS, nS)
        )
        for a in acts:
            self.T[a] = mat
            self.T_line[a] = line

    def _o(self) -> None:
        tok, nS, nZ = self.tok, len(self.S), len(self.Z)
        line = tok.line()
        acts = read_spec(tok, self.A, "action")
        if tok.peek() == ":":
            tok.expect_colon()
            ee = read_spec(tok, self.S, "state")
            if tok.peek() == ":":
                tok.expect_colon()
                zz = read_spec(tok, self.Z, "observation")
                v = tok.number()
                for a in acts:
                    self.O[np.ix_([a], ee, zz)] = v
                    self.O_line[a, ee] = line
                return
            kw = matrix_keyword(tok)
            if kw == "identity":
                raise tok.error("'identity' is a matrix form; an O row needs numbers or 'uniform'", line)
            row = np.full(nZ, 1.0 / nZ) if kw == "uniform" else tok.numbers(nZ, "O row", line)
            for a in acts:
                self.O[a, ee] = row
                self.O_line[a, ee] = line
            return
        kw = matrix_keyword(tok)
        if kw == "identity" and nS != nZ:
            raise tok.error("O 'identity' needs as many observations as states", line)
        mat = (
            np.eye(nS)
            if kw == "identity"
            else np.full((nS, nZ), 1.0 / nZ)
            if kw == "uniform"
            else tok.numbers(nS * nZ, "O matrix", line).reshape(nS, nZ)
        )
        for a in acts:
            self.O[a] = mat
            self.O_line[a] = line

    def _r(self) -> None:
        tok, nS, nZ = self.tok, len(self.S), len(self.Z)
        line = tok.line()
        acts = read_spec(tok, self.A, "action")
        tok.expect_colon()
        ss = read_spec(tok, self.S, "state")
        if tok.peek() != ":":  # R: a : s  → matrix over (s', z)
            vals = tok.numbers(nS * nZ, "R matrix", line).reshape(nS, nZ)
            self._r_store(acts, ss, None, None, vals, line)
            return
        tok.expect_colon()
        ee = read_spec(tok, self.S, "state")
        if tok.peek() != ":":  # R: a : s : s'  → row over z
            vals = tok.numbers(nZ, "R row", line)
            self._r_store(acts, ss, ee, None, vals[None, :], line)
            return
        tok.expect_colon()
        zz = read_spec(tok, self.Z, "observation")
        v = tok.number()
        self._r_store(acts, ss, ee, zz, np.array([[v]]), line)

    def _r_store(
        self, acts: list[int], ss: list[int], ee: list[int] | None, zz: list[int] | None, vals: FloatArray, line: int
    ) -> None:
        nS, nZ = len(self.S), len(self.Z)
        whole = (ee is None or len(ee) == nS) and (zz is None or len(zz) == nZ)
        constant = np.all(vals == vals.flat[0])
        if self.R_full is None and whole and constant:
            for a in acts:
                self.R_sa[a, ss] = vals.flat[0]
            self.R_entries.append((acts, ss, ee, zz, vals))
            return
        if self.R_full is None:
            if len(self.A) * nS * nS * nZ > _FULL_R_LIMIT:
                raise ModelFileError(
                    "R entries that depend on the end state or observation need a full "
                    f"R(a, s, s', z) table, too large here ({len(self.A)}×{nS}×{nS}×{nZ})",
                    self.path,
                    line,
                )
            self.R_full = np.zeros((len(self.A), nS, nS, nZ))
            for entry in self.R_entries:
                if isinstance(entry, _Batch):
                    self._r_batch(self.R_full, entry)
                else:
                    self._r_full(self.R_full, *entry)
        self._r_full(self.R_full, acts, ss, ee, zz, vals)

    @staticmethod
    def _r_batch(full: FloatArray, batch: _Batch) -> None:
        """Writes batched ``R: a : s : * : * r`` entries (one per (a, s)) into the full R table."""
        full[batch.a, batch.s] = np.asarray(batch.v)[:, None, None]

    def _r_full(
        self,
        full: FloatArray,
        acts: list[int],
        ss: list[int],
        ee: list[int] | None,
        zz: list[int] | None,
        vals: FloatArray,
    ) -> None:
        """Writes an R entry into the full R(a, s, s', z) table ``full`` (``self.R_full``)."""
        nS, nZ = len(self.S), len(self.Z)
        ee = list(range(nS)) if ee is None else ee
        zz = list(range(nZ)) if zz is None else zz
        block = np.broadcast_to(vals, (len(ee), len(zz))) if vals.shape != (len(ee), len(zz)) else vals
        for a in acts:
            for s in ss:
                full[a, s][np.ix_(ee, zz)] = block

    def _expected_reward(self) -> FloatArray:
        if self.R_full is None:
            return self.R_sa.copy()
        # R(s, a) = Σ_{s'} T(s'|s,a) Σ_z O(z|s',a) R(s,a,s',z)
        r: FloatArray = np.einsum("ase,aez,asez->as", self.T, self.O, self.R_full)
        return r

    def _check(self, mat: FloatArray, lines: IntArray, name: str, what: str) -> None:
        sums = mat.sum(axis=2)
        for a, s in zip(*np.nonzero(np.abs(sums - 1.0) > _SUM_TOL)):
            a, s = int(a), int(s)
            if lines[a, s] == 0:
                raise ModelFileError(
                    f"{name} for action {self.A[a]!r}, {what} {self.S[s]!r} is never given",
                    self.path,
                    self.last_line,
                )
            raise ModelFileError(
                f"{name} for action {self.A[a]!r}, {what} {self.S[s]!r} sums to {sums[a, s]:.6g}, not 1",
                self.path,
                int(lines[a, s]),
            )
        if np.any(mat < 0):
            a, s, _ = (int(i[0]) for i in np.nonzero(mat < 0))
            raise ModelFileError(
                f"{name} has a negative probability (action {self.A[a]!r})", self.path, int(lines[a, s])
            )
        mat /= mat.sum(axis=2, keepdims=True)


def parse_pomdp(text: str, path: str | None = None) -> FlatPomdp:
    """Parses the text of a ``.pomdp`` file. Raises ModelFileError with the line of the problem."""
    return _Parser(text, path).parse()


def read_pomdp(path: str | Path) -> FlatPomdp:
    """Reads a ``.pomdp`` file.

    Raises:
        ModelFileError: The file is missing, unreadable or malformed (with the line number).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ModelFileError(f"cannot read the file: {exc.strerror or exc}", str(p)) from exc
    return parse_pomdp(text, str(p))
