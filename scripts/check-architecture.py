#!/usr/bin/env python3
"""Checks the crate dependency rules of docs/architecture.md against cargo's graph.

    scripts/check-architecture.py [METADATA_JSON] [--doc FILE]
    scripts/check-architecture.py --self-test

Reads the table "The crates and what each may depend on" of docs/architecture.md
(columns crate | what lives there | may depend on | must not depend on), so the
doc and the check cannot drift, and the dependency graph from
`cargo metadata --format-version 1 --locked --all-features` (no build; or from
METADATA_JSON, a saved output of that command). Exits 0 when every rule holds,
1 listing each broken rule as `crate -> dep (rule: "...")`, 2 when the table or
the metadata cannot be read or the table uses a word this check does not know.
Plain standard-library Python 3.11.

What is checked

- The graph: normal dependencies only (an edge with a dependency kind of "normal";
  dev-dependencies, which reach only a crate's tests, and build-dependencies, which
  reach only its build script, are dropped), for every target platform (a
  Windows-only dependency counts too), with every feature on (`--all-features`: a
  rule holds whatever features a build turns on, `security` included). cargo
  unifies features over the workspace, so a crate can show the optional
  dependencies another member turns on: that can only add edges, never hide one.
- "must not depend on": transitively, through workspace and external crates alike.
  "quad-report must not depend on ROS" means no chain of normal dependencies from
  quad-report reaches rustdds: it must not pull in ROS at all, whoever asks for it.
  Each entry is a word of VOCABULARY below or the name of a crate of Cargo.lock;
  any other entry stops the check (exit 2): a new kind of rule in the doc must be
  taught to this check first, and a misspelt crate name does not pass unnoticed.
  EXCEPTIONS lists the chains allowed all the same, each with its reason; an
  exception that no longer matches anything is an error, so it is removed when
  upstream is fixed.
- Layering, from "may depend on": its workspace crates give each crate the crates
  below it. A direct dependency between workspace crates must be allowed by the
  row, directly or through the crates that row allows (quad-report may use
  quad-model, through quad-sim); anything else, an upward or a sideways edge, is
  reported. That relation must have no cycle, and every workspace member must have
  a row. The external crates of that column are not checked (a row names the main
  ones, not thiserror or anyhow).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import re
import subprocess
import sys
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DOC = REPO / "docs" / "architecture.md"
TABLE_HEADING = "## The crates and what each may depend on"
COLUMNS = ("crate", "what lives there", "may depend on", "must not depend on")
CARGO_METADATA = ["cargo", "metadata", "--format-version", "1", "--locked", "--all-features"]


@dataclass(frozen=True)
class Word:
    """What a word of the "must not depend on" column stands for."""

    meaning: str
    #: crate names, or fnmatch patterns such as "tokio-*"
    crates: tuple[str, ...] = ()
    #: every workspace member (but the crate of the row)
    workspace: bool = False


_ASYNC = ("tokio", "tokio-*", "futures", "futures-*", "async-*", "smol", "mio")

#: The words of the "must not depend on" column, lower-case, with the crates each stands for.
VOCABULARY: dict[str, Word] = {
    "ros": Word(
        "a ROS 2 client library or DDS implementation, or this project's ROS 2 edge over them "
        "(ros2-common, ROS 2 conventions without a ROS stack, is not ROS)",
        ("ros2-client", "rustdds", "rclrs", "r2r", "rosrust", "cyclors", "cyclonedds-rs", "dust_dds", "ros2-edge"),
    ),
    "async": Word("an async runtime, the futures library or an async I/O reactor", _ASYNC),
    "i/o": Word(
        "reading or writing outside the process's memory: async runtimes, sockets and system calls beyond std, "
        "file and wire formats (serde itself, a data model, is not I/O; serde_json is), terminals, recordings, "
        "images; libc is not listed (std needs it, and pure crates use it to count cores)",
        _ASYNC
        + ("socket2", "nix", "rustix")
        + ("serde_json", "serde_yaml", "serde_yaml_ng", "csv", "toml", "cdr-encoding", "mcap")
        + ("png", "image", "plotters", "plotters-*")
        + ("clap", "indicatif", "console"),
    ),
    "plots": Word("plotting and image encoding", ("plotters", "plotters-*", "png", "image")),
    "the wall clock": Word(
        "crates that read or format the wall clock (the std clock, std::time::SystemTime and Instant, "
        "is not a dependency: this check cannot see it)",
        ("chrono", "time", "quanta", "coarsetime", "web-time", "instant"),
    ),
    "anything of this project": Word("every workspace member", workspace=True),
    "this project's physics or laws": Word(
        "the vehicle model, the control laws and the simulation", ("quad-model", "quad-control", "quad-sim")
    ),
}


@dataclass(frozen=True)
class Allowance:
    """A dependency a rule forbids, allowed because every chain to it passes through `through`."""

    crate: str
    dep: str
    through: str
    reason: str


#: None today. (The nodes reached clap through ros2-client 0.12.1, which listed
#: it as a library dependency for its msggen binary, until the ros2-client patch
#: made it optional: patches/ros2-client-0.12.1/README.md, change 6.)
EXCEPTIONS: tuple[Allowance, ...] = ()


class ConfigError(Exception):
    """The table, the metadata or the vocabulary cannot be used: exit 2."""


@dataclass
class Row:
    crate: str
    may: list[str]
    must_not: list[str]
    line: int


@dataclass
class Graph:
    names: dict[str, str]  # package id -> crate name
    workspace: dict[str, str]  # workspace crate name -> package id
    edges: dict[str, list[str]] = field(default_factory=dict)  # package id -> normal dependencies' ids

    def crate_names(self) -> set[str]:
        return set(self.names.values())


# --- the table ------------------------------------------------------------------------------------


def _cells(line: str) -> list[str]:
    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    return [c.strip() for c in re.split(r"(?<!\\)\|", inner)]


def entries(cell: str) -> list[str]:
    """The comma-separated entries of a cell, without backticks, emphasis and (remarks)."""
    text = cell
    while True:  # innermost remarks first: "(a (b), c)"
        text, found = re.subn(r"\([^()]*\)", "", text)
        if not found:
            break
    text = text.replace("`", "").replace("*", "").replace("\u2019", "'")
    return [e.strip() for e in text.split(",") if e.strip()]


def parse_table(text: str, source: str = "docs/architecture.md") -> list[Row]:
    lines = text.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == TABLE_HEADING)
    except StopIteration:
        raise ConfigError(f'{source}: no heading "{TABLE_HEADING}"') from None
    # the first table line after the heading, outside the fenced blocks (the diagram has lines starting with |)
    i, fenced = start + 1, False
    while i < len(lines) and (fenced or not lines[i].startswith("|")) and not lines[i].startswith("## "):
        fenced ^= lines[i].lstrip().startswith("```")
        i += 1
    if i >= len(lines) or not lines[i].startswith("|"):
        raise ConfigError(f'{source}: no table under "{TABLE_HEADING}"')
    header = [c.lower() for c in _cells(lines[i])]
    try:
        index = {name: header.index(name) for name in COLUMNS}
    except ValueError:
        raise ConfigError(f"{source}:{i + 1}: the table's columns are {header}, expected {list(COLUMNS)}") from None
    rows = []
    for n in range(i + 2, len(lines)):
        line = lines[n]
        if not line.startswith("|"):
            break
        cells = _cells(line)
        if len(cells) != len(header):
            raise ConfigError(f"{source}:{n + 1}: {len(cells)} cells, the header has {len(header)}")
        crate = cells[index["crate"]].strip("` ")
        rows.append(
            Row(crate, entries(cells[index["may depend on"]]), entries(cells[index["must not depend on"]]), n + 1)
        )
    if not rows:
        raise ConfigError(f'{source}: the table under "{TABLE_HEADING}" has no rows')
    return rows


# --- the graph ------------------------------------------------------------------------------------


def load_graph(metadata: dict) -> Graph:
    try:
        names = {p["id"]: p["name"] for p in metadata["packages"]}
        workspace = {names[i]: i for i in metadata["workspace_members"]}
        nodes = metadata["resolve"]["nodes"]
    except (KeyError, TypeError) as e:
        raise ConfigError(f"the metadata has no {e} (was it made with --no-deps?)") from None
    graph = Graph(names, workspace)
    for node in nodes:
        graph.edges[node["id"]] = [
            d["pkg"] for d in node["deps"] if any(k.get("kind") is None for k in d.get("dep_kinds", [{}]))
        ]
    return graph


def cargo_metadata() -> dict:
    cmd = CARGO_METADATA + ["--manifest-path", str(REPO / "Cargo.toml")]
    try:
        out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        raise ConfigError(f"{' '.join(cmd)}: {e}") from None
    return json.loads(out)


def reach(graph: Graph, start: str, avoid: frozenset[str] = frozenset()) -> dict[str, str | None]:
    """Every package reachable from `start` by normal dependencies (not entering a crate named in
    `avoid`), each with the package it was first reached from (a shortest chain)."""
    parent: dict[str, str | None] = {start: None}
    queue = deque([start])
    while queue:
        pkg = queue.popleft()
        for dep in graph.edges.get(pkg, []):
            if dep not in parent and graph.names[dep] not in avoid:
                parent[dep] = pkg
                queue.append(dep)
    return parent


def chain(graph: Graph, parent: dict[str, str | None], pkg: str) -> list[str]:
    names = []
    node: str | None = pkg
    while node is not None:
        names.append(graph.names[node])
        node = parent[node]
    return names[::-1]


# --- the rules ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Rule:
    crate: str
    entry: str  # as written in the table
    patterns: tuple[str, ...]

    def forbids(self, name: str) -> bool:
        return name != self.crate and any(fnmatch.fnmatchcase(name, p) for p in self.patterns)


def rules_of(rows: list[Row], graph: Graph, vocabulary: dict[str, Word], source: str) -> list[Rule]:
    known = graph.crate_names()
    rules = []
    for row in rows:
        for entry in row.must_not:
            word = vocabulary.get(entry.lower())
            if word is not None:
                patterns = tuple(graph.workspace) if word.workspace else word.crates
            elif entry in known:
                patterns = (entry,)
            else:
                raise ConfigError(
                    f'{source}:{row.line}: {row.crate} "must not depend on" {entry!r}, which is neither a word this '
                    f"check knows ({', '.join(sorted(vocabulary))}) nor a crate of Cargo.lock: teach "
                    f"scripts/check-architecture.py what it means (VOCABULARY)"
                )
            rules.append(Rule(row.crate, entry, patterns))
    return rules


def check_rows(rows: list[Row], graph: Graph, vocabulary: dict[str, Word], source: str) -> None:
    seen: dict[str, int] = {}
    for row in rows:
        if row.crate not in graph.workspace:
            raise ConfigError(f"{source}:{row.line}: {row.crate!r} is not a workspace member")
        if row.crate in seen:
            raise ConfigError(
                f"{source}:{row.line}: {row.crate} has a second row (the first at line {seen[row.crate]})"
            )
        seen[row.crate] = row.line
        for entry in row.may:
            if entry not in graph.crate_names() and entry.lower() not in vocabulary:
                raise ConfigError(
                    f'{source}:{row.line}: {row.crate} "may depend on" {entry!r}, which is neither a crate of '
                    f"Cargo.lock nor a word this check knows"
                )
    missing = sorted(set(graph.workspace) - set(seen))
    if missing:
        raise ConfigError(f"{source}: no row for the workspace member(s) {', '.join(missing)}")


def allowed_below(rows: list[Row], graph: Graph, source: str) -> dict[str, set[str]]:
    """Each crate's workspace crates below it: its "may depend on" workspace entries, and theirs, and so on."""
    direct = {row.crate: {e for e in row.may if e in graph.workspace} for row in rows}
    below: dict[str, set[str]] = {}

    def visit(crate: str, path: list[str]) -> set[str]:
        if crate in path:
            cycle = " -> ".join(path[path.index(crate) :] + [crate])
            raise ConfigError(f'{source}: the "may depend on" column has a cycle: {cycle}')
        if crate not in below:
            result: set[str] = set()
            for dep in direct.get(crate, set()):
                result |= {dep} | visit(dep, path + [crate])
            below[crate] = result
        return below[crate]

    for crate in direct:
        visit(crate, [])
    return below


@dataclass
class Report:
    violations: list[str] = field(default_factory=list)
    excused: list[str] = field(default_factory=list)
    edges: int = 0
    rules: int = 0


def check(
    rows: list[Row],
    graph: Graph,
    vocabulary: dict[str, Word] = VOCABULARY,
    exceptions: tuple[Allowance, ...] = EXCEPTIONS,
    source: str = "docs/architecture.md",
) -> Report:
    check_rows(rows, graph, vocabulary, source)
    rules = rules_of(rows, graph, vocabulary, source)
    report = Report(rules=len(rules), edges=sum(len(v) for v in graph.edges.values()))
    used: set[Allowance] = set()

    for rule in rules:
        start = graph.workspace[rule.crate]
        parent = reach(graph, start)
        for pkg in parent:
            name = graph.names[pkg]
            if pkg == start or not rule.forbids(name):
                continue
            path = chain(graph, parent, pkg)
            how = "direct" if len(path) == 2 else "through " + " -> ".join(path[1:-1])
            line = f'{rule.crate} -> {name} (rule: "{rule.entry}"; {how})'
            excuse = next((e for e in exceptions if (e.crate, e.dep) == (rule.crate, name)), None)
            if excuse is not None:
                used.add(excuse)
            if excuse is not None and pkg not in reach(graph, start, frozenset({excuse.through})):
                report.excused.append(f"{line}: allowed, {excuse.reason}")
            else:
                report.violations.append(line)

    for e in exceptions:
        if e not in used:
            raise ConfigError(
                f"the exception {e.crate} -> {e.dep} through {e.through} matches nothing any more: "
                f"remove it from EXCEPTIONS in scripts/check-architecture.py (and from {source})"
            )

    below = allowed_below(rows, graph, source)
    may = {row.crate: row.may for row in rows}
    for crate, pkg in sorted(graph.workspace.items()):
        for dep in graph.edges.get(pkg, []):
            name = graph.names[dep]
            if name in graph.workspace and name not in below[crate]:
                allowed = ", ".join(may[crate]) or "nothing"
                report.violations.append(
                    f'{crate} -> {name} (rule: layering; "{crate}" may depend on "{allowed}", which does not '
                    f"reach {name})"
                )
    return report


def run(
    metadata: dict, doc_text: str, source: str = "docs/architecture.md", exceptions: tuple[Allowance, ...] = EXCEPTIONS
) -> int:
    rows = parse_table(doc_text, source)
    graph = load_graph(metadata)
    report = check(rows, graph, exceptions=exceptions, source=source)
    for line in report.excused:
        print(f"check-architecture: {line}")
    if report.violations:
        print(f"check-architecture: {len(report.violations)} forbidden dependencies (the table of {source}):")
        for line in report.violations:
            print(f"  {line}")
        return 1
    ruled = sum(1 for row in rows if row.must_not)
    print(
        f"check-architecture: the rules of {ruled} crates ({report.rules} entries) and the layering of the "
        f"{len(rows)} crates of {source} hold over {report.edges} normal dependency edges"
    )
    return 0


# --- self-test -------------------------------------------------------------------------------------

SELF_TEST_DOC = """\
# Architecture

## The crates and what each may depend on

| crate | what lives there | may depend on | must not depend on |
|---|---|---|---|
| `core` | the laws | serde | ROS, async |
| `app` | the binary (`main`) | core, helper (a remark, with a comma) | ROS |
| `edge` | the ROS edge | ros2-client | anything of this project |

After the table.
"""


def synthetic_metadata(workspace: list[str], deps: dict[str, list[tuple[str, str | None]]]) -> dict:
    """cargo metadata for crates `deps` (name -> [(dependency, kind: None, "dev" or "build")])."""
    names = set(workspace) | set(deps) | {d for ds in deps.values() for d, _ in ds}

    def pkg_id(name: str) -> str:
        return f"path+file:///ws/{name}#0.1.0" if name in workspace else f"registry+crates#{name}@1.0.0"

    return {
        "packages": [{"id": pkg_id(n), "name": n} for n in sorted(names)],
        "workspace_members": [pkg_id(n) for n in workspace],
        "resolve": {
            "nodes": [
                {
                    "id": pkg_id(n),
                    "deps": [
                        {"name": d, "pkg": pkg_id(d), "dep_kinds": [{"kind": kind, "target": None}]}
                        for d, kind in deps.get(n, [])
                    ],
                }
                for n in sorted(names)
            ]
        },
    }


def self_test() -> int:
    import tempfile
    import unittest

    WS = ["core", "app", "edge"]
    CLEAN = {
        "core": [("serde", None), ("tokio", "dev")],
        "app": [("core", None), ("helper", None), ("rustdds", "build")],
        "helper": [("libm", None)],
        "edge": [("ros2-client", None)],
        "ros2-client": [("rustdds", None), ("clap", None)],
        "rustdds": [("mio", None)],
    }

    def checked(deps: dict, doc: str = SELF_TEST_DOC, exceptions: tuple[Allowance, ...] = ()) -> Report:
        return check(parse_table(doc, "doc"), load_graph(synthetic_metadata(WS, deps)), exceptions=exceptions)

    def with_dep(crate: str, dep: str, kind: str | None = None) -> dict:
        deps = {k: list(v) for k, v in CLEAN.items()}
        deps.setdefault(crate, []).append((dep, kind))
        return deps

    class T(unittest.TestCase):
        def test_the_table_is_read(self) -> None:
            rows = parse_table(SELF_TEST_DOC)
            self.assertEqual([r.crate for r in rows], WS)
            self.assertEqual(rows[1].may, ["core", "helper"])
            self.assertEqual(rows[0].must_not, ["ROS", "async"])
            self.assertEqual(entries("`a` (one (two), three), b (four)"), ["a", "b"])

        def test_the_clean_graph_passes_dev_and_build_dependencies_are_ignored(self) -> None:
            self.assertEqual(checked(CLEAN).violations, [])

        def test_a_direct_forbidden_edge_is_caught(self) -> None:
            self.assertEqual(checked(with_dep("core", "tokio")).violations, ['core -> tokio (rule: "async"; direct)'])

        def test_a_forbidden_edge_through_an_external_crate_is_caught(self) -> None:
            v = checked(with_dep("helper", "ros2-client")).violations
            self.assertIn('app -> ros2-client (rule: "ROS"; through helper)', v)
            self.assertIn('app -> rustdds (rule: "ROS"; through helper -> ros2-client)', v)

        def test_anything_of_this_project(self) -> None:
            v = checked(with_dep("edge", "core")).violations
            self.assertIn('edge -> core (rule: "anything of this project"; direct)', v)

        def test_an_upward_edge_is_caught(self) -> None:
            v = checked(with_dep("core", "app")).violations
            self.assertTrue(any(line.startswith("core -> app (rule: layering;") for line in v), v)

        def test_an_unknown_word_stops_the_check(self) -> None:
            doc = SELF_TEST_DOC.replace("ROS, async |", "ROS, async, GUI |")
            with self.assertRaisesRegex(ConfigError, "'GUI', which is neither a word"):
                checked(CLEAN, doc)

        def test_a_workspace_member_without_a_row_stops_the_check(self) -> None:
            doc = "\n".join(line for line in SELF_TEST_DOC.splitlines() if not line.startswith("| `edge`"))
            with self.assertRaisesRegex(ConfigError, "no row for the workspace member"):
                checked(CLEAN, doc)

        def test_a_cycle_in_may_depend_on_stops_the_check(self) -> None:
            doc = SELF_TEST_DOC.replace("| serde |", "| app |")
            with self.assertRaisesRegex(ConfigError, "cycle"):
                checked(CLEAN, doc)

        def test_exceptions(self) -> None:
            doc = SELF_TEST_DOC.replace("| anything of this project |", "| clap |")
            allow = (Allowance("edge", "clap", "ros2-client", "upstream"),)
            report = checked(CLEAN, doc, allow)
            self.assertEqual(report.violations, [])
            self.assertEqual(len(report.excused), 1)
            # a second chain to clap, not through ros2-client, is not excused
            self.assertEqual(
                checked(with_dep("edge", "clap"), doc, allow).violations, ['edge -> clap (rule: "clap"; direct)']
            )
            # an exception nothing needs any more is an error
            with self.assertRaisesRegex(ConfigError, "matches nothing"):
                checked(CLEAN, SELF_TEST_DOC, allow)

        def test_the_script_fails_on_a_forbidden_edge(self) -> None:
            with tempfile.TemporaryDirectory() as tmp:
                meta, doc = Path(tmp, "metadata.json"), Path(tmp, "architecture.md")
                doc.write_text(SELF_TEST_DOC)

                def script(deps: dict) -> subprocess.CompletedProcess:
                    meta.write_text(json.dumps(synthetic_metadata(WS, deps)))
                    cmd = [sys.executable, __file__, str(meta), "--doc", str(doc), "--no-exceptions"]
                    return subprocess.run(cmd, capture_output=True, text=True)

                result = script(with_dep("core", "tokio"))
                self.assertEqual(result.returncode, 1, result.stdout + result.stderr)
                self.assertIn('core -> tokio (rule: "async"; direct)', result.stdout)
                result = script(CLEAN)
                self.assertEqual(result.returncode, 0, result.stdout + result.stderr)

        def test_the_projects_table_is_read(self) -> None:
            rows = parse_table(DOC.read_text())
            self.assertGreater(len(rows), 0)
            for row in rows:
                for entry in row.must_not:
                    self.assertRegex(entry, r"^[\w' /-]+$", f"{row.crate}: {entry!r}")

    result = unittest.TextTestRunner(verbosity=1).run(unittest.defaultTestLoader.loadTestsFromTestCase(T))
    return 0 if result.wasSuccessful() else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("metadata", nargs="?", type=Path, help="a saved `cargo metadata` JSON (default: run cargo)")
    ap.add_argument("--doc", type=Path, default=DOC, help="the markdown file with the table (default: %(default)s)")
    ap.add_argument("--self-test", action="store_true", help="run the check's own tests on made-up graphs")
    ap.add_argument("--no-exceptions", action="store_true", help="ignore EXCEPTIONS (for a made-up table and graph)")
    args = ap.parse_args()
    if args.self_test:
        return self_test()
    try:
        metadata = json.loads(args.metadata.read_text()) if args.metadata else cargo_metadata()
        doc_text = args.doc.read_text()
        source = str(args.doc.relative_to(REPO)) if args.doc.is_relative_to(REPO) else str(args.doc)
        return run(metadata, doc_text, source, () if args.no_exceptions else EXCEPTIONS)
    except (ConfigError, OSError, json.JSONDecodeError) as e:
        print(f"check-architecture: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
