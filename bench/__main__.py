"""Runs benchmarks and writes their sections into docs/benchmarks.md.

Usage: ``python -m bench [NAME ...]`` (default: all). A benchmark is a module
``bench/bench_<NAME>.py`` with a function ``run() -> str`` that returns a Markdown
section. Sections of benchmarks not run this time are kept as they were, so one
benchmark can be refreshed without re-running the others.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib
import os
import pkgutil
import re
import sys
from pathlib import Path

from bench.common import machine_description
from nvp.io import atomic_write_text

DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
HEADER = """# Benchmarks

Measured with `./run.sh bench` (or `python -m bench NAME` for one section). Each section
says the machine and date it was measured on; numbers are medians (and p95) over repeated
runs. Targets come from the issues; every verdict (met / not met) is computed from the
measurement. Figures measured elsewhere (the C++ SARSOP references) are labelled as such, with
their source.
"""


def available() -> list[str]:
    """Names of the benchmarks (modules ``bench/bench_<NAME>.py``)."""
    here = Path(__file__).resolve().parent
    return sorted(m.name[len("bench_") :] for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))


def read_sections(text: str) -> dict[str, str]:
    """The ``<!-- bench:NAME -->`` sections of docs/benchmarks.md by name."""
    sections = {}
    for m in re.finditer(r"<!-- bench:(\w+) -->\n(.*?)<!-- /bench:\1 -->", text, re.S):
        sections[m.group(1)] = m.group(2)
    return sections


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("names", nargs="*", help=f"benchmarks to run (default: all of {available()})")
    args = parser.parse_args(argv)
    names = args.names or available()
    unknown = [n for n in names if n not in available()]
    if unknown:
        print(f"bench: unknown benchmark(s) {unknown}; known: {available()}", file=sys.stderr)
        return 2
    sections = read_sections(DOC.read_text()) if DOC.exists() else {}
    stamp = f"_Machine: {machine_description()}; measured {dt.date.today().isoformat()}._\n\n"
    for name in names:
        print(f"bench: running {name} ...", file=sys.stderr, flush=True)
        module = importlib.import_module(f"bench.bench_{name}")
        body = module.run()
        # Re-read just before writing, so a benchmark run elsewhere meanwhile keeps its section.
        sections = read_sections(DOC.read_text()) if DOC.exists() else {}
        sections[name] = stamp + body.strip() + "\n"
        out = HEADER + "".join(f"\n<!-- bench:{k} -->\n{v}<!-- /bench:{k} -->\n" for k, v in sorted(sections.items()))
        atomic_write_text(DOC, out)
        print(f"bench: {name} written to {DOC}", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(0)  # skip interpreter teardown (nanobind leak warnings from OMPL)


if __name__ == "__main__":
    raise SystemExit(main())
