"""A mutation run over the rules every result rests on: ``python -m tests.mutants`` (a bench, run by hand;
not part of ``.ci/run``).

Each mutant changes one thing in one function of a target module (a comparison, arithmetic or boolean operator
swapped, a constant moved by one, a ``not`` dropped, a statement deleted), in a copy of this checkout; the test
files that cover the module then run on the copy with ``-x`` and a timeout. A mutant is killed when a test fails,
survives when every test passes (the diff is printed: a one-line break of the rule no test sees), timed out when
the tests ran past the limit (counted as killed: the break hangs or slows a run). Mutants are drawn per module
with a seed (``--per-module``, ``--seed``), so a run is repeatable and bounded.

    python -m tests.mutants                      # every target, 2 workers
    python -m tests.mutants --only bootstrap -j 1
    python -m tests.mutants --list               # the mutants that would run, without running them
    python -m tests.mutants --retest before.txt  # only the survivors of an earlier run's output, again
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import dataclasses
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class Target:
    """A module, the functions of it whose every line a result rests on, and the test files that cover them."""

    name: str
    path: str
    functions: tuple[str, ...]
    """``name`` or ``Class.name`` (a class alone: all its methods)."""
    tests: tuple[str, ...]
    select: str = ""
    """a ``pytest -k`` expression narrowing ``tests`` to those of the functions mutated (empty: all)."""


NOT_THE_REAL_RUN = "not run_without_database_lands"
"""The journal's acceptance test trains a real run (30-45 s at load 13): left out, a break only it sees shows as a
survivor, and gets an in-process test of its own."""
GRID_TESTS = ("tests/study/grid/test_grids_catalogue.py", "tests/study/grid/test_grid_language.py",
              "tests/study/grid/test_grid.py", "tests/study/grid/test_overrides.py", "tests/study/grid/test_grid_refusals.py")
GRID_SELECT = "not retry_runs_with_them and not dry_run_with_overrides"
"""The grid reader's refusals and what it reads (20-30 s in all): not the override test that trains a run, nor the
dry run's, whose console line wraps at the copy's longer path."""
# The covering tests are chosen for speed as well: the in-process lease test, not the three real launchers
# (minutes); pytest's start-up (10-20 s) is most of what a killed mutant costs.
TARGETS = (
    Target("augment ops", "agent/augment/ops.py", ("PadCrop",), ("tests/agent/augment/test_augment.py",),
           "pad_crop or moves_pixels or identity or exact or seed or build_errors"),
    Target("augment strength", "agent/augment/strength.py", ("uniform_upto", "split_pads", "draw_strength"),
           ("tests/agent/augment/test_augment.py",),
           "pad_crop or rand_pr or pad_resize or range or strength or build_errors"),
    Target("fusion schemes", "agent/augment/fusion.py", ("Composing", "Sampling", "Mixing"),
           ("tests/agent/augment/test_fusion.py", "tests/agent/augment/test_augment.py"),
           "test_fusion or fused or bank"),
    Target("cycaug schedule", "agent/augment/fusion.py", ("Cycling",),
           ("tests/agent/augment/test_fusion.py", "tests/agent/augment/test_augment.py"),
           "test_fusion or cycling or build_errors"),
    Target("final-score rule", "study/read/study_data.py", ("reasons", "load", "score_matrix", "matrix"),
           ("tests/study/reports/test_reports.py", "tests/study/reports/test_partial_reports.py",
            "tests/study/read/test_final_scores.py"),
           "test_final_scores or missing_data_policy or nan_in_the_final or fewer_final or without_any_evaluation or database_holds or "
           "curves_draw or progress_per"),
    Target("bootstrap", "study/read/bootstrap.py", (), ("tests/study/read/test_bootstrap.py",)),
    Target("run id", "study/grid/model.py", ("run_id", "digest"), ("tests/study/grid/test_grid.py",)),
    Target("journal", "study/journal/__init__.py", ("record", "Journal", "read", "head", "continues_at",
                                                     "salvaged_attempt", "last_attempt", "finished"),
           ("tests/study/journal/test_journal.py",), NOT_THE_REAL_RUN),
    Target("landing", "study/store/landing.py", ("_superseded", "_after", "apply_records", "_stale_claim"),
           ("tests/study/journal/test_journal.py", "tests/study/journal/test_records.py",
            "tests/study/launch/test_claims.py", "tests/study/store/test_landing.py"),
           f"(test_journal or test_records or test_landing or claim_the_attempt_went_on_without) and {NOT_THE_REAL_RUN}"),
    Target("record kinds", "study/store/kinds.py", (
        "_same", "_start", "_begin_attempt", "_run_at", "_resume", "_current", "_landing", "_within_budget", "_finish",
        "_fail", "_eval", "_metrics", "_advance", "_schedule", "_checkpoint"),
        ("tests/study/journal/test_journal.py", "tests/study/journal/test_records.py",
         "tests/study/launch/test_claims.py", "tests/study/store/test_landing.py"),
        f"(test_journal or test_records or test_landing or claim_the_attempt_went_on_without) and {NOT_THE_REAL_RUN}"),
    Target("lease claim", "study/store/leases.py", ("Leases.claim", "Leases.renew_leases", "Leases.release"),
           ("tests/study/launch/test_leases.py",), "lease_is_held or heartbeat_stopped"),
    Target("grid reader", "study/grid/syntax.py", (), GRID_TESTS, GRID_SELECT),
    Target("grid yaml", "study/grid/yamlsource.py", (), GRID_TESTS, GRID_SELECT),
    Target("grid settings", "study/grid/settings.py", (), GRID_TESTS, GRID_SELECT),
    Target("grid axes", "study/grid/axes.py", (), GRID_TESTS, GRID_SELECT),
    Target("grid assemble", "study/grid/assemble.py", (), GRID_TESTS, GRID_SELECT),
)

EQUIVALENT = (
    # (file, text of the line before, mutated line's text or "" for any mutant of that line, why no test can see it)
    ("agent/augment/ops.py", "if not bool(pad.any()):", "pass",
     "a zero pad's shortcut: the gather at offset 0 gives the same pixels (a copy, not x itself)"),
    ("agent/augment/fusion.py", "self.draw_banks(0)", "",
     "build() draws every bank from the run's seed right after construction, over these"),
    ("study/read/study_data.py", 'int(c.get("eval_episodes", 0) or 0)', "or 1",
     "every stored config has eval_episodes >= 1 (a bounded RunConfig field); 0 or 1 is never read"),
    ("study/read/study_data.py", 'int(c.get("eval_episodes", 0) or 0)', '"eval_episodes", 1)',
     "every stored config has eval_episodes >= 1: the default is never read"),
    ("study/read/study_data.py", 'runs["last_episodes"] = pd.to_numeric(runs.last_episodes).astype(float)', "pass",
     "a dtype (int where every run has an evaluation): the comparisons and messages read the same numbers"),
    ("study/read/study_data.py", 'runs["last_frame"] = pd.to_numeric(runs.last_frame).astype(float)', "pass",
     "a dtype: the comparisons and messages read the same numbers"),
    ("study/read/bootstrap.py", "tasks = matrices[0].shape[1] if matrices else 0", "else 1",
     "no caller stacks zero cells (each returns {} first)"),
    ("study/journal/__init__.py", "first = f.readline(MAX_LINE_BYTES + 1)", "MAX_LINE_BYTES + 0",
     "differs only for a first line of MAX_LINE_BYTES + 1 bytes, which read() refuses anyway"),
    ("study/journal/__init__.py", 'last = max((r["attempt"] for r in records), default=0)', "default=1",
     "the default is read only when there is no record, and then no record is a finish either way"),
    ("study/grid/yamlsource.py", "super().__init__(message)", "pass",
     "BaseException.__new__ already keeps the arguments (the message) as args; __init__ only sets them again"),
    ("study/store/landing.py", "batch = _Batch(s, preload=len(records) > PRELOAD_ABOVE)", ">= PRELOAD_ABOVE",
     "how the existing rows are read (one query per run, or per record) at a batch of exactly 20, not what lands"),
    ("study/store/leases.py", "for chunk in chunks(list(run_ids), 500)", "if run_ids is not None else",
     "the size of the batches of bound parameters, not what is released"),
    ("study/store/leases.py", "RunRow.lease_until <= now))", "lease_until < now",
     "a lease ending at the very microsecond of the claim"),
)
"""Mutants known to change no behaviour a result or a user can see: listed with the table, not hidden."""


def equivalent_because(mutant: Mutant) -> str | None:
    for path, before, after, why in EQUIVALENT:
        if mutant.target.path == path and before in mutant.before and after.replace(" ", "") in mutant.after.replace(
                " ", ""):
            return why
    return None


SWAPS: dict[type, type] = {
    ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq, ast.NotEq: ast.Eq,
    ast.In: ast.NotIn, ast.NotIn: ast.In, ast.Is: ast.IsNot, ast.IsNot: ast.Is,
    ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.FloorDiv, ast.Div: ast.Mult, ast.FloorDiv: ast.Mult,
    ast.Mod: ast.FloorDiv, ast.And: ast.Or, ast.Or: ast.And,
}


@dataclasses.dataclass(frozen=True)
class Mutant:
    target: Target
    where: str
    """function and line, for the table."""
    lines: tuple[int, int]
    """first and last line (1-based) of the source replaced."""
    before: str
    after: str

    def diff(self) -> str:
        return "\n".join([f"--- {self.target.path}:{self.lines[0]} ({self.where})"]
                         + [f"- {line}" for line in self.before.splitlines()]
                         + [f"+ {line}" for line in self.after.splitlines()])


def _scopes(tree: ast.Module, names: tuple[str, ...]) -> list[tuple[str, ast.AST]]:
    """The function (and method) nodes named, with their qualified names; every function where ``names`` is
    empty."""
    found: list[tuple[str, ast.AST]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                qual = f"{prefix}{child.name}"
                chosen = not names or qual in names or prefix.rstrip(".") in names
                if isinstance(child, ast.ClassDef):
                    visit(child, qual + ".")
                elif chosen:
                    found.append((qual, child))
    visit(tree, "")
    return found


def _docstring(node: ast.AST) -> bool:
    return isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)


def _deletable(node: ast.AST) -> bool:
    """Statements whose deletion leaves code that runs: a call or check for its effect, a branch, a raise, an
    update in place (deleting a plain assignment only leaves a name undefined, which any test sees)."""
    if isinstance(node, ast.Assign):
        return all(isinstance(t, (ast.Attribute, ast.Subscript)) for t in node.targets)
    return isinstance(node, (ast.Expr, ast.If, ast.Raise, ast.AugAssign, ast.Assert, ast.Continue, ast.Break))


def _replace(source_lines: list[str], node: ast.AST, new_text: str) -> tuple[tuple[int, int], str, str]:
    """The lines spanning ``node`` with the node's text replaced by ``new_text``: (lines, before, after)."""
    first, last = node.lineno, node.end_lineno
    before = "".join(source_lines[first - 1:last])
    head = source_lines[first - 1][:node.col_offset]
    tail = source_lines[last - 1][node.end_col_offset:]
    return (first, last), before.rstrip("\n"), (head + new_text + tail).rstrip("\n")


def _operator_mutations(node: ast.AST, in_fstrings: set) -> list[str]:
    """The texts ``node`` is replaced by: a swapped comparison, arithmetic or boolean operator, a dropped
    ``not``, a number one more and one less."""
    if isinstance(node, ast.Compare):
        return [ast.unparse(ast.Compare(node.left, [*node.ops[:i], SWAPS[type(op)](), *node.ops[i + 1:]],
                                        node.comparators))
                for i, op in enumerate(node.ops) if type(op) in SWAPS]
    if isinstance(node, ast.BinOp) and type(node.op) in SWAPS:
        return [ast.unparse(ast.BinOp(node.left, SWAPS[type(node.op)](), node.right))]
    if isinstance(node, ast.BoolOp):
        return [ast.unparse(ast.BoolOp(SWAPS[type(node.op)](), node.values))]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        grouped = isinstance(node.operand, (ast.BoolOp, ast.Compare))
        return [f"({ast.unparse(node.operand)})" if grouped else ast.unparse(node.operand)]
    is_number = isinstance(node, ast.Constant) and type(node.value) in (int, float)
    if is_number and node not in in_fstrings and not isinstance(node.value, bool):
        return [repr(node.value + 1)] + ([repr(node.value - 1)] if node.value != 0 else [])
    return []


def mutants_of(target: Target) -> list[Mutant]:
    source = (ROOT / target.path).read_text()
    lines = source.splitlines(keepends=True)
    tree = ast.parse(source)
    out: list[Mutant] = []

    def add(where: str, node: ast.AST, new_text: str) -> None:
        span, before, after = _replace(lines, node, new_text)
        if before != after:
            out.append(Mutant(target, f"{where}:{node.lineno}", span, before, after))

    in_fstrings = {n for f in ast.walk(tree) if isinstance(f, ast.JoinedStr) for n in ast.walk(f)}
    for qual, fn in _scopes(tree, target.functions):
        for node in ast.walk(fn):
            if node is fn or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue  # a nested function is walked with its parent; mutations below still reach it
            for text in _operator_mutations(node, in_fstrings):
                add(qual, node, text)
            own_line = isinstance(node, ast.stmt) and lines[node.lineno - 1][:node.col_offset].strip() == ""
            if own_line and not _docstring(node) and _deletable(node):
                add(qual, node, "pass")
    return out


def _mutated_source(mutant: Mutant, original: str) -> str:
    lines = original.splitlines(keepends=True)
    first, last = mutant.lines
    return "".join(lines[:first - 1]) + mutant.after + "\n" + "".join(lines[last:])


def _run_tests(copy: Path, target: Target, timeout: float, show: bool = False) -> str:
    """``killed``, ``survived`` or ``timeout``: the covering tests on ``copy`` (``show``: print what failed)."""
    env = {**os.environ, "PYTHONPATH": str(copy), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "OMP_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
           "--no-header", "-W", "ignore", *target.tests, *(["-k", target.select] if target.select else [])]
    try:
        proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, timeout=timeout, start_new_session=True)
    except subprocess.TimeoutExpired:
        return "timeout"
    if proc.returncode and show:
        print(proc.stdout.decode(errors="replace")[-3000:], file=sys.stderr)
    return "survived" if proc.returncode == 0 else "killed"


def _copy_checkout(into: Path) -> Path:
    copy = into / "tree"
    ignore = shutil.ignore_patterns(".git", "__pycache__", "*.pyc", ".pytest_cache", "*.egg-info")
    shutil.copytree(ROOT, copy, ignore=ignore, symlinks=True)
    if (ROOT.parent / "shared").is_dir():  # the published data the tests read beside the checkout
        (into / "shared").symlink_to(ROOT.parent / "shared")
    return copy


def _worker(job: tuple[Mutant, Path, float]) -> tuple[Mutant, str, float]:
    mutant, copy, timeout = job
    path = copy / mutant.target.path
    original = path.read_text()
    path.write_text(_mutated_source(mutant, original))  # the copy's text: edits to the checkout meanwhile do not leak
    start = time.monotonic()
    try:
        return mutant, _run_tests(copy, mutant.target, timeout), time.monotonic() - start
    finally:
        path.write_text(original)


def _baseline(job: tuple[Target, Path]) -> tuple[Target, str, float]:
    """The unmutated tests of ``target``; run twice before they are called failing (a test that fails once on a
    loaded machine must not cost the whole run), what failed printed."""
    target, copy = job
    for _ in range(2):
        start = time.monotonic()
        outcome = _run_tests(copy, target, 1800, show=True)
        if outcome == "survived":
            break
    return target, outcome, time.monotonic() - start


def _baselines(targets: list[Target], copies: list[Path]) -> dict[str, float] | None:
    """Each target's limit: its unmutated tests must pass, and a mutant may take three times as long plus
    start-up. The targets' baselines run as many at once as there are copies."""
    timeouts = {}
    with concurrent.futures.ThreadPoolExecutor(len(copies)) as pool:
        jobs = [(t, copies[i % len(copies)]) for i, t in enumerate(targets)]
        for target, outcome, seconds in pool.map(_baseline, jobs):
            if outcome != "survived":
                print(f"{target.name}: the tests fail on the unmutated tree; fix that first", file=sys.stderr)
                return None
            timeouts[target.name] = 3 * seconds + 20
            print(f"baseline {target.name}: {seconds:.0f} s", flush=True)
    return timeouts


def _carried(log: Path, drawn: list[Mutant]) -> tuple[list[tuple[Mutant, str, float]], list[Mutant]]:
    """``--retest LOG``: the outcomes LOG (an earlier run's output, same seed and draw) gives the mutants it
    killed, and the mutants to run again: those it lists as survivors, those that timed out (on a loaded machine
    a survivor may just be slow) and any it did not test. Sound because tests are only added between the runs:
    a test that failed on a mutant fails on it still."""
    text = log.read_text()
    listed = text.split("\nsurvivors (", 1)[1].split("\n", 1)[1] if "\nsurvivors (" in text else ""
    survivors = {"\n".join(line for line in block.splitlines() if not line.startswith("  (equivalent"))
                 for block in listed.split("\n\n")}
    outcomes: dict[tuple[str, str], list[str]] = {}
    for found in re.finditer(r"^\[\d+/\d+\] (killed)\s+\d+ s  (.+)  (\S+)$", text, re.M):
        outcomes.setdefault((found[2], found[3]), []).append(found[1])
    carried, again = [], []
    for m in drawn:
        left = outcomes.get((m.target.name, m.where), [])
        if m.diff() in survivors or not left:
            again.append(m)
        else:
            carried.append((m, left.pop(0), 0.0))
    return carried, again


def _run(drawn: list[Mutant], copies: list[Path], timeouts: dict[str, float]) -> list[tuple[Mutant, str, float]]:
    """Each mutant on a free copy, as many at once as there are copies."""
    results: list[tuple[Mutant, str, float]] = []
    with concurrent.futures.ThreadPoolExecutor(len(copies)) as pool:
        free = list(copies)
        pending: dict = {}
        queue = list(drawn)
        while queue or pending:
            while queue and free:
                m, c = queue.pop(0), free.pop()
                pending[pool.submit(_worker, (m, c, timeouts[m.target.name]))] = c
            done, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for f in done:
                free.append(pending.pop(f))
                results.append(f.result())
                m, outcome, seconds = results[-1]
                print(f"[{len(results)}/{len(drawn)}] {outcome:8} {seconds:5.0f} s  {m.target.name}  {m.where}",
                      flush=True)
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.mutants", description=__doc__.split("\n\n")[0])
    parser.add_argument("--per-module", type=int, default=30, help="mutants drawn per target (0: all)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("-j", "--jobs", type=int, default=2, help="mutants tested at once (one copy each)")
    parser.add_argument("--only", action="append", default=[], help="targets whose name contains this")
    parser.add_argument("--list", action="store_true", help="print the mutants drawn and stop")
    parser.add_argument("--retest", type=Path, metavar="LOG",
                        help="run again only the survivors and time-outs of an earlier run's output LOG (same draw)")
    args = parser.parse_args(argv)
    targets = [t for t in TARGETS if not args.only or any(o in t.name for o in args.only)]
    rng = random.Random(args.seed)
    drawn: list[Mutant] = []
    for t in TARGETS:  # drawn for every target, then kept for those chosen: --only runs the same mutants
        every = mutants_of(t)
        chosen = sorted(rng.sample(every, min(args.per_module, len(every))) if args.per_module else every,
                        key=lambda m: m.lines)
        drawn += chosen if t in targets else []
    if args.list:
        for m in drawn:
            print(m.diff())
        print(f"{len(drawn)} mutants")
        return 0
    carried, to_run = _carried(args.retest, drawn) if args.retest else ([], drawn)
    if args.retest:
        print(f"{len(carried)} outcomes kept from {args.retest}; {len(to_run)} mutants run again", flush=True)
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="mutants-") as tmp:
        copies = [_copy_checkout(Path(tmp) / f"w{i}") for i in range(max(1, args.jobs))]
        timeouts = _baselines([t for t in targets if any(m.target is t for m in to_run)], copies)
        if timeouts is None:
            return 2
        results = carried + _run(to_run, copies, timeouts)
    print_table(targets, sorted(results, key=lambda r: drawn.index(r[0])), time.monotonic() - started)
    return 0


def print_table(targets: list[Target], results: list[tuple[Mutant, str, float]], seconds: float) -> None:
    print(f"\n{'module':20} {'mutants':>7} {'killed':>6} {'survived':>8} {'timed out':>9} {'score':>6}")
    totals = [0, 0, 0, 0]
    for t in targets:
        mine = [o for m, o, _ in results if m.target is t]
        row = [len(mine), mine.count("killed"), mine.count("survived"), mine.count("timeout")]
        totals = [a + b for a, b in zip(totals, row, strict=True)]
        score = (row[1] + row[3]) / row[0] if row[0] else float("nan")
        print(f"{t.name:20} {row[0]:7} {row[1]:6} {row[2]:8} {row[3]:9} {score:6.0%}")
    score = (totals[1] + totals[3]) / totals[0] if totals[0] else float("nan")
    print(f"{'all':20} {totals[0]:7} {totals[1]:6} {totals[2]:8} {totals[3]:9} {score:6.0%}")
    print(f"run time: {seconds:.0f} s")
    survivors = [m for m, o, _ in results if o == "survived"]
    known = [m for m in survivors if equivalent_because(m)]
    if totals[0] > len(known):
        print(f"score without the {len(known)} known equivalent mutants: "
              f"{(totals[1] + totals[3]) / (totals[0] - len(known)):.0%}")
    if survivors:
        print(f"\nsurvivors ({len(survivors)}):")
        for m in sorted(survivors, key=lambda m: (m.target.path, m.lines)):
            why = equivalent_because(m)
            print(m.diff() + (f"\n  (equivalent: {why})" if why else "") + "\n")


if __name__ == "__main__":
    sys.exit(main())
