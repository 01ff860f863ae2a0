"""Mutation testing: how many small deliberate bugs in a module the tests that import it notice. Prints one JSON
object.

Each mutant changes one operator or constant of the module's source (mutmut's operators: ``<`` and ``<=``,
``>`` and ``>=``, ``==`` and ``!=``, ``in`` and ``not in``, ``is`` and ``is not``, ``+`` and ``-``, ``*`` and ``/``,
``//`` to ``/``, ``%`` to ``*``, ``and`` and ``or``, ``not x`` to ``x``, ``+=`` and ``-=``, an integer ``n`` to
``n + 1``, a float ``x`` to ``x + 1.0``, ``True`` and ``False``, a string ``s`` to ``"XX" + s + "XX"``; docstrings
are left alone). Two kinds of site are left out as provably equivalent, not judged one by one: the strings of
``__all__`` (it names what ``from module import *`` takes; no code here or in the tests star-imports, and a wrong
name there would fail at that import, not change behaviour) and a change that leaves the code as it was (a float
too large for ``+ 1.0`` to change it, e.g. float32's largest value ``3.4028234663852886e+38``: the mutant's source
is the original's). Mutants judged equivalent one by one are listed in :data:`EQUIVALENT` (the line's code, the
change, and why no test can tell), reported with their reason and not run; the score is killed over the rest. The
module's tests (the selection in :data:`MODULES`, non-slow ones) run against each mutant in
a forked child of a process that has already imported the heavy libraries, in a copy of the tree; a mutant is
*killed* when a test fails (or the run exceeds its timeout), *survives* otherwise. The score is killed over
mutants run; survivors are listed (line, change) so each can be judged equivalent or turned into a test.

    python benchmarks/mutation.py [--module NAME]... [--sample N] [--seed S] [--timeout S] [--survivors-of JSON]

``--sample N`` runs N mutants drawn at random (seeded) from all of a module's; 0 runs all. Each mutant's outcome is
printed to stderr as it comes (``module:line change: outcome``). ``--survivors-of JSON`` runs only the mutants an
earlier run's output lists as survivors (by line and change), against the tests as they are now.
"""

from __future__ import annotations

import ast
import json
import os
import random
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

MODULES: dict[str, list[str]] = {
    "groundstation/mission/validate.py": [
        "tests/groundstation/mission/test_validate_mutants.py",
        "tests/groundstation/mission/test_validate.py",
        "tests/groundstation/mission/test_validate_fence.py",
        "tests/groundstation/mission/test_items3d.py",
    ],
    "groundstation/mavlink/mission_client.py": [
        "tests/groundstation/mavlink/test_transfer_branches.py",
        "tests/groundstation/mavlink/test_mission_client_mutants.py",
        "tests/groundstation/mavlink/test_transfer.py",
    ],
    "vehicle_sim/autopilot/failsafe.py": [
        "tests/vehicle_sim/autopilot/test_gcs_failsafe.py",
        "tests/vehicle_sim/autopilot/test_failsafe_timer.py",
    ],
    "vehicle_sim/autopilot/fence.py": [
        "tests/vehicle_sim/autopilot/test_fence_mutants.py",
        "tests/vehicle_sim/autopilot/test_fence_zones.py",
        "tests/vehicle_sim/autopilot/test_autopilot.py",
    ],
    "groundstation/mission/items.py": [
        "tests/groundstation/mission/test_items_mutants.py",
        "tests/groundstation/mission/test_items.py",
        "tests/groundstation/mission/test_files.py",
    ],
    "bnirl/likelihood.py": ["tests/bnirl/test_likelihood.py", "tests/bnirl/test_likelihood_mutants.py"],
    "bnirl/exact.py": ["tests/bnirl/test_sampler.py", "tests/bnirl/test_exact_mutants.py"],
}
"""Each module and the tests that import it (what a mutant of it is run against), the quick targeted ones first
(the run stops at the first failure, so a killed mutant costs only the tests before it)."""

TRANSFER_STATE_VALUE = (
    "a TransferState member's value: the states are compared by identity, their values never read or shown"
)
EQUIVALENT: dict[str, dict[tuple[str, str], str]] = {
    "groundstation/mission/items.py": {
        ("for a, b in zip(sent.items[from_seq:], got.items[from_seq:], strict=True):", "True -> False"): (
            "mission_differences returns before this line unless both missions have the same length (this line "
            "as main has it, once merged)"
        ),
    },
    "groundstation/mission/validate.py": {
        ('enabled = params.get("FENCE_ENABLE", 1) != 0', "1 -> 2"): (
            "the default only has to differ from 0 (FENCE_ENABLE absent: taken as on); 1 and 2 both do"
        ),
        ('if params.get("GF_ACTION", 1) == 0:', "1 -> 2"): (
            "the default only has to differ from 0 (GF_ACTION absent: the fence acts); 1 and 2 both do"
        ),
    },
    "groundstation/mavlink/mission_client.py": {
        ('target_system = getattr(msg, "target_system", 0)', "0 -> 1"): (
            "every message a transfer subscribes to (MESSAGE_TYPES) has target_system, in MAVLink 1 and 2: the "
            "default is never used"
        ),
        ('target_component = getattr(msg, "target_component", 0)', "0 -> 1"): (
            "every message a transfer subscribes to (MESSAGE_TYPES) has target_component, in MAVLink 1 and 2: the "
            "default is never used"
        ),
        ("self._last_progress_s = 0.0", "0.0 -> 1.0"): (
            "overwritten by start(), the transfer's beginning, which run_transfer (and every test) calls before any "
            "message or timeout"
        ),
        (
            'STARTING = "waiting for the vehicle\'s first answer"',
            "'waiting for the vehi' -> 'XX...XX'",
        ): TRANSFER_STATE_VALUE,
        ('TRANSFERRING = "transferring items"', "'transferring items' -> 'XX...XX'"): TRANSFER_STATE_VALUE,
        ('DONE = "done"', "'done' -> 'XX...XX'"): TRANSFER_STATE_VALUE,
        ('FAILED = "failed"', "'failed' -> 'XX...XX'"): TRANSFER_STATE_VALUE,
        ("if self.state is TransferState.STARTING or self.last_sent is None:", "Or -> And"): (
            "an unfinished upload is STARTING exactly while last_sent is None (on_message sets both together, "
            "nothing else sets either), so the two tests always agree"
        ),
        (
            "elif self.count is not None and msg.seq == len(self.received) and msg.seq < self.count:",
            "Lt -> LtE",
        ): (
            "seq == len(received) == count would need every item received, and then the download is DONE and "
            "on_message returns before this line"
        ),
        ("patience = Patience(retries, retries + 1)", "Add -> Sub"): (
            "Patience raises max_attempts to at least retries + 1, so retries - 1 gives the same budget"
        ),
        ("if not patience.timed_out(link.rx_from_vehicle != mark):", "NotEq -> Eq"): (
            "with max_attempts = retries + 1 (the line above) the attempts bound ends the wait at the same send as "
            "the silent-timeouts bound, heard from or not: the flag cannot change the outcome"
        ),
        ("same_float32(p, q) for p, q in zip((*a.params, a.z), (*b.params, b.z), strict=True)", "True -> False"): (
            "both tuples are four params and z: always five long"
        ),
        ("for a, b in zip(wire, got, strict=True):", "True -> False"): (
            "the line before raises unless len(got) == len(wire)"
        ),
    },
    "vehicle_sim/autopilot/failsafe.py": {
        ('LOST, REGAINED = "lost", "regained"', "'lost' -> 'XX...XX'"): (
            "an event token: returned by check() and compared only with the constant itself (vehicle_sim/sim.py), "
            "never shown or sent"
        ),
        ('LOST, REGAINED = "lost", "regained"', "'regained' -> 'XX...XX'"): (
            "an event token: returned by check() and compared only with the constant itself (vehicle_sim/sim.py), "
            "never shown or sent"
        ),
    },
    "bnirl/exact.py": {
        ("return dict(zip(keys, probs.tolist(), strict=True))", "True -> False"): (
            "keys and values are appended together, one each per state, so the two always have the same length "
            "and zip's strict check cannot fire"
        ),
    },
}
"""Mutants judged equivalent, by module: (the stripped source line, the change) -> why no test can notice it."""

SWAP_COMPARE = {
    ast.Lt: ast.LtE,
    ast.LtE: ast.Lt,
    ast.Gt: ast.GtE,
    ast.GtE: ast.Gt,
    ast.Eq: ast.NotEq,
    ast.NotEq: ast.Eq,
    ast.In: ast.NotIn,
    ast.NotIn: ast.In,
    ast.Is: ast.IsNot,
    ast.IsNot: ast.Is,
}
SWAP_BINOP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Div}
SWAP_BINOP.update({ast.Mod: ast.Mult, ast.Pow: ast.Mult})


@dataclass(frozen=True)
class Mutant:
    """One change: the index of the node in a walk of the tree, its line, and what it does."""

    index: int
    line: int
    change: str


def _docstring_nodes(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = getattr(node, "body", [])
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
        if isinstance(node, ast.Assign | ast.AnnAssign | ast.Expr) and isinstance(
            getattr(node, "value", None), ast.Constant
        ):
            if isinstance(node, ast.Expr):
                out.add(id(node.value))  # an attribute docstring (a bare string after an assignment)
    return out


def _dunder_all_strings(tree: ast.AST) -> set[int]:
    """The string constants listed in a module-level ``__all__`` (mutating them changes no behaviour)."""
    out = set()
    for node in getattr(tree, "body", []):
        targets = (
            node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        )
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) and node.value is not None:
            out |= {id(c) for c in ast.walk(node.value) if isinstance(c, ast.Constant) and isinstance(c.value, str)}
    return out


def _formatted_parts(tree: ast.AST) -> set[int]:
    return {id(v) for node in ast.walk(tree) if isinstance(node, ast.JoinedStr) for v in node.values}


def mutation_of(node: ast.AST, skip: set[int]) -> str | None:
    """What mutating ``node`` does (None: not a mutation site)."""
    if isinstance(node, ast.Compare) and type(node.ops[0]) in SWAP_COMPARE:
        return f"{type(node.ops[0]).__name__} -> {SWAP_COMPARE[type(node.ops[0])].__name__}"
    if isinstance(node, ast.BinOp) and type(node.op) in SWAP_BINOP:
        return f"{type(node.op).__name__} -> {SWAP_BINOP[type(node.op)].__name__}"
    if isinstance(node, ast.AugAssign) and type(node.op) in (ast.Add, ast.Sub):
        return f"{type(node.op).__name__}= -> {SWAP_BINOP[type(node.op)].__name__}="
    if isinstance(node, ast.BoolOp):
        return f"{type(node.op).__name__} -> {'Or' if isinstance(node.op, ast.And) else 'And'}"
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        return "not x -> x"
    if isinstance(node, ast.Constant) and id(node) not in skip:
        v = node.value
        if isinstance(v, bool):
            return f"{v} -> {not v}"
        if isinstance(v, int):
            return f"{v} -> {v + 1}"
        if isinstance(v, float):
            return f"{v!r} -> {v + 1.0!r}"
        if isinstance(v, str) and v:
            return f"{v[:20]!r} -> 'XX...XX'"
    return None


def _apply(node: ast.AST) -> None:
    if isinstance(node, ast.Compare):
        node.ops[0] = SWAP_COMPARE[type(node.ops[0])]()
    elif isinstance(node, ast.BinOp | ast.AugAssign):
        node.op = SWAP_BINOP[type(node.op)]()
    elif isinstance(node, ast.BoolOp):
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
    elif isinstance(node, ast.Constant):
        v = node.value
        node.value = (
            (not v)
            if isinstance(v, bool)
            else v + 1
            if isinstance(v, int)
            else v + 1.0
            if isinstance(v, float)
            else "XX" + v + "XX"
        )


class _NotRemover(ast.NodeTransformer):
    def __init__(self, target: int) -> None:
        self.target = target

    def visit_UnaryOp(self, node: ast.UnaryOp) -> ast.AST:
        self.generic_visit(node)
        return node.operand if id(node) == self.target else node


def mutants(source: str) -> list[Mutant]:
    """Every mutation site of ``source``, in walk order."""
    tree = ast.parse(source)
    skip = _docstring_nodes(tree) | _formatted_parts(tree) | _dunder_all_strings(tree)
    unchanged = ast.unparse(tree)
    out = []
    for k, node in enumerate(ast.walk(tree)):
        change = mutation_of(node, skip)
        if change is not None:
            mutant = Mutant(k, getattr(node, "lineno", 0), change)
            if mutated_source(source, mutant) != unchanged:  # else the same program: nothing to notice
                out.append(mutant)
    return out


def mutated_source(source: str, mutant: Mutant) -> str:
    """``source`` with ``mutant`` applied."""
    tree = ast.parse(source)
    node = list(ast.walk(tree))[mutant.index]
    if isinstance(node, ast.UnaryOp):
        tree = _NotRemover(id(node)).visit(tree)
    else:
        _apply(node)
    return ast.unparse(ast.fix_missing_locations(tree))


def _run_tests(tree: Path, tests: list[str], timeout_s: float) -> str:
    """'killed', 'survived' or 'timeout': the selected tests in a forked child working in ``tree``."""
    pid = os.fork()
    if pid == 0:  # the child: run pytest quietly, exit with its status
        try:
            os.chdir(tree)
            sys.path.insert(0, str(tree))
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            import pytest

            code = pytest.main(
                [*tests, "-x", "-q", "-p", "no:cacheprovider", "-m", "not slow", "--no-header", "-o", "addopts="]
            )
            os._exit(int(code))
        except BaseException:  # noqa: BLE001 - any failure to run counts as a failure
            os._exit(99)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return "survived" if os.waitstatus_to_exitcode(status) == 0 else "killed"
        time.sleep(0.02)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return "timeout"


def run_module(
    module: str, tests: list[str], sample: int, seed: int, timeout_s: float, only: set[tuple[int, str]] | None = None
) -> dict:
    """Mutation score of one module against its tests (a copy of the tree, the module replaced per mutant)."""
    source = (ROOT / module).read_text()
    every = mutants(source)
    lines = source.splitlines()
    judged = EQUIVALENT.get(module, {})
    equivalent = [
        {"line": m.line, "change": m.change, "why": judged[(lines[m.line - 1].strip(), m.change)]}
        for m in every
        if (lines[m.line - 1].strip(), m.change) in judged
    ]
    candidates = [m for m in every if (lines[m.line - 1].strip(), m.change) not in judged]
    if only is not None:  # the survivors of an earlier run (every mutant at such a line with such a change)
        candidates = [m for m in candidates if (m.line, m.change) in only]
    chosen = candidates if sample <= 0 or sample >= len(candidates) else random.Random(seed).sample(candidates, sample)
    work = Path(tempfile.mkdtemp(prefix="mutation-"))
    try:
        for name in ("bnirl", "groundstation", "vehicle_sim", "tests", "missions", "pyproject.toml"):
            src = ROOT / name
            (shutil.copytree if src.is_dir() else shutil.copy)(src, work / name)
        target = work / module
        baseline = _run_tests(work, tests, timeout_s * 3)
        results: dict[str, list[dict]] = {"killed": [], "survived": [], "timeout": []}
        for m in sorted(chosen, key=lambda x: x.index):
            target.write_text(mutated_source(source, m))
            outcome = _run_tests(work, tests, timeout_s)
            results[outcome].append({"line": m.line, "change": m.change})
            print(f"{module}:{m.line} {m.change}: {outcome}", file=sys.stderr, flush=True)
        target.write_text(source)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    killed = len(results["killed"]) + len(results["timeout"])
    return {
        "module": module,
        "tests": tests,
        "baseline": baseline,
        "mutants_total": len(every),
        "equivalent": equivalent,
        "mutants_run": len(chosen),
        "killed": len(results["killed"]),
        "timeouts": len(results["timeout"]),
        "survived": len(results["survived"]),
        "score": round(killed / len(chosen), 3) if chosen else None,
        "survivors": results["survived"],
    }


def main() -> None:
    args = sys.argv[1:]

    def option(name: str, default: str) -> str:
        return args[args.index(name) + 1] if name in args else default

    chosen = [args[i + 1] for i, a in enumerate(args) if a == "--module"] or list(MODULES)
    sample, seed, timeout_s = (
        int(option("--sample", "60")),
        int(option("--seed", "0")),
        float(option("--timeout", "60")),
    )
    import hypothesis.strategies  # noqa: F401 - the heavy third-party imports are done once, before the forks
    import numpy  # noqa: F401
    import pymavlink.dialects.v20.ardupilotmega  # noqa: F401
    import pymavlink.mavutil  # noqa: F401
    import pymavlink.mavwp  # noqa: F401
    import pytest  # noqa: F401
    import scipy.special  # noqa: F401

    previous = option("--survivors-of", "")
    only: dict[str, set[tuple[int, str]]] = {}
    if previous:
        for result in json.loads(Path(previous).read_text())["modules"]:
            only[result["module"]] = {(s["line"], s["change"]) for s in result["survivors"]}
    out = [run_module(m, MODULES[m], sample, seed, timeout_s, only.get(m, set()) if previous else None) for m in chosen]
    command = " ".join(["python", "benchmarks/mutation.py", *args])
    print(json.dumps({"command": command, "sample": sample, "seed": seed, "modules": out}))


if __name__ == "__main__":
    main()
