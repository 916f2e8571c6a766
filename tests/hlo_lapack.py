"""Which LAPACK calls of a compiled XLA:CPU program may run at the same time.

jaxlib 0.10's batched LAPACK kernels (Cholesky, LU, QR, triangular solve, SVD, eigh, ...) split a
large enough batch into chunks, schedule the chunks on XLA's intra-op thread pool and block that
pool thread until they are done. Two such calls that the program may execute concurrently can
each hold one of a 2-core machine's two pool threads while waiting for chunks that no free
thread is left to run: the program hangs for ever (reproduced here with two independent
``jnp.linalg.cholesky`` of 16 x 50 x 50; native stacks show both pool threads in
``jax::ParallelBatchMap``). Programs of this project must therefore never hold two batched
LAPACK calls that do not depend on each other and both split.

:func:`concurrent_lapack_pairs` reads the optimised HLO text (``jit(f).lower(...).compile()
.as_text()``) and returns those pairs. It is conservative: the thunk runtime may still order two
flagged calls through buffer reuse, never the other way round.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple


FAN_OUT_WORK = {"potrf": 1e5, "trsm": 3e4, "getrf": 3e4}
"""``batch * n**3`` (``n`` the larger of the matrix dimensions) from which a call counts as
splitting its batch, by LAPACK routine; others use ``DEFAULT_FAN_OUT_WORK``. Measured on jaxlib
0.10.2 (the chunk size passed to ``jax::ParallelBatchMap``, 2 threads), about 6x above these:
Cholesky splits 13500 x 4 x 4 (chunks of 9524), 1000 x 10 x 10 (601) and 8 x 50 x 50 (5); the
triangular solve 16384 x 4 x 4 (12500) and 1024 x 16 x 16 (782); LU 4096 x 4 x 4 (3125) and
4 x 50 x 50 (2); SVD 512 x 4 x 4 (313) but not 300 x 4 x 4."""

DEFAULT_FAN_OUT_WORK = 3e3

_COMPUTATION = re.compile(r"^(?:ENTRY\s+)?%([\w.\-]+)\s*\(.*\{\s*$")
_INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%([\w.\-]+)\s*=\s*(.*)$")
_NAME = re.compile(r"%([\w.\-]+)")
_LAPACK_TARGET = re.compile(r'custom_call_target="(lapack_\w+)"')
_SHAPE = re.compile(r"[a-z]\w*\[([\d,]*)\]")


class LapackCall(NamedTuple):
    computation: str
    instruction: str
    target: str
    batch: int
    n: int

    def fans_out(self, min_work: float | None = None) -> bool:
        if min_work is None:
            routine = self.target.removeprefix("lapack_")[1:].removesuffix("_ffi")  # dpotrf -> potrf
            min_work = FAN_OUT_WORK.get(routine, DEFAULT_FAN_OUT_WORK)
        return self.batch > 1 and self.batch * self.n**3 >= min_work


def _parse(hlo_text: str) -> dict[str, dict[str, str]]:
    """computation name -> {instruction name: right-hand side}."""
    computations: dict[str, dict[str, str]] = {}
    current = None
    for line in hlo_text.splitlines():
        if current is None:
            m = _COMPUTATION.match(line)
            if m:
                current = computations.setdefault(m.group(1), {})
            continue
        if line.strip() == "}":
            current = None
            continue
        m = _INSTRUCTION.match(line)
        if m:
            current[m.group(1)] = m.group(2)
    if not computations:
        raise ValueError("no HLO computations found: pass the text of a compiled program")
    return computations


def _lapack_call(computation: str, name: str, rhs: str) -> LapackCall | None:
    target = _LAPACK_TARGET.search(rhs)
    if target is None:
        return None
    dims = [int(d) for d in _SHAPE.search(rhs).group(1).split(",") if d]  # the first result
    batch = math.prod(dims[:-2]) if len(dims) > 2 else 1
    n = max(dims[-2:]) if dims else 1
    return LapackCall(computation, name, target.group(1), batch, n)


def _fanning_calls(computations, comp: str, name: str, min_work: float | None, memo) -> list[LapackCall]:
    """The fanning-out LAPACK calls that instruction ``name`` runs, itself or in the
    computations it calls (while bodies, conditionals, calls)."""
    key = (comp, name)
    if key not in memo:
        memo[key] = []
        rhs = computations[comp][name]
        call = _lapack_call(comp, name, rhs)
        found = [call] if call is not None and call.fans_out(min_work) else []
        for ref in _NAME.findall(rhs):
            if ref in computations and ref != comp:
                for inner in computations[ref]:
                    found += _fanning_calls(computations, ref, inner, min_work, memo)
        memo[key] = found
    return memo[key]


def concurrent_lapack_pairs(
    hlo_text: str, min_work: float | None = None
) -> list[tuple[LapackCall, LapackCall]]:
    """Pairs of batch-splitting LAPACK calls with no data or control path between their
    instructions in one computation. ``min_work`` overrides :data:`FAN_OUT_WORK`; 0 counts every
    batched call, so that a program free of pairs stays free at any batch size."""
    computations = _parse(hlo_text)
    memo: dict = {}
    pairs = []
    for comp, body in computations.items():
        operands = {name: [r for r in _NAME.findall(rhs) if r in body and r != name]
                    for name, rhs in body.items()}  # fmt: skip
        sites = {name: _fanning_calls(computations, comp, name, min_work, memo) for name in body}
        sites = {name: calls for name, calls in sites.items() if calls}
        if len(sites) < 2:
            continue
        ancestors: dict[str, set[str]] = {}

        def ancestors_of(name):
            if name not in ancestors:
                seen, stack = set(), list(operands[name])
                while stack:
                    a = stack.pop()
                    if a not in seen:
                        seen.add(a)
                        stack.extend(operands[a])
                ancestors[name] = seen
            return ancestors[name]

        names = sorted(sites)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                if a not in ancestors_of(b) and b not in ancestors_of(a):
                    pairs.append((sites[a][0], sites[b][0]))
    return pairs
