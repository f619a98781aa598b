"""The ``catmdp`` command line.

Exit codes: 0 success; 1 a check ran and found a violation (not a morphism, a
theorem's condition fails, a law has a counterexample); 2 bad input (unreadable
file, invalid MDP, bad arguments).  Errors are one readable line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from fractions import Fraction
from pathlib import Path

from .errors import BAD_INPUT, CatMDPError

OK, FOUND = 0, 1


def _load(path, kind=None):
    from . import io
    return io.load(path, kind=kind)


def _read_mdp(spec: str):
    """An MDP from a file (.npz native, PRISM prefix/.tra, .json dict form) or gym:ENV_ID."""
    from . import io
    if spec.startswith("gym:"):
        import gymnasium
        return io.from_gymnasium(gymnasium.make(spec[4:]))
    p = Path(spec)
    if p.suffix == ".json":
        import json

        from .mdp import MDP
        return MDP.from_dict(json.loads(p.read_text()))
    if p.suffix in (".tra", ".lab", ".trew", ".srew") or (not p.exists() and Path(spec + ".tra").exists()):
        return io.read_prism(str(p.with_suffix("")) if p.suffix else spec)
    return io.load(spec, kind="MDP")


def _write_mdp(M, spec: str) -> None:
    from . import io
    p = Path(spec)
    if p.suffix == ".json":
        import dataclasses
        import json

        def plain(labels):  # JSON keys must be strings or numbers: composite labels become text
            if labels is None or all(isinstance(x, (str, int)) for x in labels):
                return labels
            return tuple(str(x) for x in labels)

        M = dataclasses.replace(M, state_labels=plain(M.state_labels), action_labels=plain(M.action_labels))
        p.write_text(json.dumps(M.to_dict(), indent=1))
    elif p.suffix == ".tra":
        io.write_prism(M, str(p.with_suffix("")))
    elif p.suffix == ".npz":
        io.save(M, spec)
    else:
        raise CatMDPError(f"unknown output format for {spec!r} (use .npz, .json or .tra)")


def _gamma(text: str, exact: bool):
    try:
        return Fraction(text) if exact else float(Fraction(text))
    except (ValueError, ZeroDivisionError) as exc:
        raise CatMDPError(f"gamma {text!r} is not a number") from exc


def cmd_demo(args) -> int:
    from .demo import run
    return OK if run() else FOUND


def cmd_check(args) -> int:
    m = _load(args.morphism, kind="Morphism")
    vs = m.violations(atol=args.atol)
    print(f"{m!r}")
    for v in vs[: args.show]:
        print(f"  {v}")
    if vs:
        print(f"not a morphism: {len(vs)} violations")
        return FOUND
    facts = {"injective": m.is_injective(), "surjective": m.is_surjective(), "full": m.is_full(),
             "homomorphism": m.is_homomorphism()}
    print("morphism: all three conditions hold; " + ", ".join(f"{k}: {v}" for k, v in facts.items()))
    if args.subprocess and not m.is_injective():
        print("not a subprocess (not injective)")
        return FOUND
    if args.full and not (m.is_injective() and m.is_full()):
        print("not a full subprocess")
        return FOUND
    return OK


def cmd_pushout(args) -> int:
    from . import io
    from .colimit import pushout
    m1, m2 = _load(args.m1, kind="Morphism"), _load(args.m2, kind="Morphism")
    po = pushout(m1, m2)
    a, b = po.legs
    print(f"pushout apex: {po.apex!r}")
    print(f"  leg 1: {a.kind()}, f = {a.f.tolist()[:20]}{' ...' if len(a.f) > 20 else ''}")
    print(f"  leg 2: {b.kind()}, f = {b.f.tolist()[:20]}{' ...' if len(b.f) > 20 else ''}")
    if args.output:
        io.save(po.apex, args.output)
        print(f"apex written to {args.output}")
    return OK


def cmd_solve(args) -> int:
    import numpy as np

    from . import solve
    M = _read_mdp(args.mdp)
    exact = args.exact
    if exact and not M.is_exact:
        M = M.to_exact(max_denominator=args.max_denominator)
    g = _gamma(args.gamma, exact)
    t0 = time.perf_counter()
    res = solve.policy_iteration(M, g, exact=True) if exact else solve.solve(M, g, method=args.method,
                                                                                tol=args.tol)
    dt = time.perf_counter() - t0
    print(f"{M!r}: {res.method}, {res.iterations} iterations, bound {res.bound}, {dt:.3f} s")
    n = min(M.n_states, args.show)
    names = M.state_labels or range(M.n_states)
    for s in range(n):
        a = int(res.policy[s])
        act = (M.action_labels[a] if M.action_labels else a) if a >= 0 else "-"
        print(f"  {names[s]}: v = {res.values[s]}, policy = {act}")
    if M.n_states > n:
        print(f"  ... ({M.n_states - n} more states)")
    if args.output:
        np.savez(args.output, values=np.asarray([str(v) for v in res.values]) if exact else res.values,
                 policy=res.policy)
        print(f"values and policy written to {args.output}")
    return OK


def cmd_verify(args) -> int:
    if args.laws:
        from .laws import all_laws, run_laws
        print(f"{'law':44s} {'cases':>6s} {'counterexamples':>15s} {'time':>8s}  smallest counterexample")
        bad = 0

        def show(r):
            nonlocal bad
            tag = " (paper; expected false)" if r.law.expected_false else ""
            print(f"{r.law.name:44s} {r.cases:6d} {r.counterexamples:15d} {r.seconds:7.1f}s  "
                  f"{r.smallest[:200]}{tag}", flush=True)
            if r.counterexamples and not r.law.expected_false:
                bad += 1
            if not r.counterexamples and r.law.expected_false:
                print("    (no counterexample found in this many cases)")

        run_laws(args.cases, seed=args.seed, progress=show, laws=all_laws())
        return FOUND if bad else OK
    from .theorem3 import check_theorem3, counterexample
    exact = not args.float
    if args.zigzag:
        examples = [(args.zigzag, _load(args.zigzag, kind="ZigZag"))]
    else:
        from .demo import lift_zigzag
        examples = [("built-in: Lift (reach <- reached -> lift)", lift_zigzag()),
                    ("built-in: smallest counterexample to Theorem 3 as stated", counterexample())]
    result = OK
    for name, Z in examples:
        g = _gamma(args.gamma, exact)
        r = check_theorem3(Z, g, exact=exact)
        print(f"== {name}\n{r}\n")
        if args.zigzag and not r.optimal:
            result = FOUND
    return result


def cmd_minimize(args) -> int:
    from . import io
    from .reduce import minimize
    M = _read_mdp(args.mdp)
    t0 = time.perf_counter()
    q = minimize(M)
    print(f"{M!r} -> {q.target!r} in {time.perf_counter() - t0:.3f} s "
          f"({M.n_states} -> {q.target.n_states} states)")
    if args.output:
        io.save(q, args.output)
        print(f"quotient morphism written to {args.output}")
    return OK


def cmd_convert(args) -> int:
    M = _read_mdp(args.input)
    _write_mdp(M, args.output)
    print(f"{M!r} written to {args.output}")
    return OK


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="catmdp", description="The category of MDPs, computable "
                                "(Reduce, Reuse, Recycle).")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="the worked example: a zig-zag, its pushout, a Theorem 3 check")
    c = sub.add_parser("check", help="check a saved morphism (.npz) against the three conditions")
    c.add_argument("morphism")
    c.add_argument("--atol", type=float, default=1e-9, help="float tolerance (exact MDPs: exact)")
    c.add_argument("--subprocess", action="store_true", help="also require injective")
    c.add_argument("--full", action="store_true", help="also require a full subprocess")
    c.add_argument("--show", type=int, default=20, help="violations to print")
    po = sub.add_parser("pushout", help="pushout of a span of two saved morphisms")
    po.add_argument("m1")
    po.add_argument("m2")
    po.add_argument("-o", "--output", help="write the apex (.npz)")
    s = sub.add_parser("solve", help="solve an MDP (.npz, .json, PRISM .tra, or gym:ENV_ID)")
    s.add_argument("mdp")
    s.add_argument("--gamma", default="0.95")
    s.add_argument("--exact", action="store_true", help="exact rational policy iteration")
    s.add_argument("--max-denominator", type=int, default=10**6,
                   help="with --exact on a float MDP: rationalise with this denominator bound")
    s.add_argument("--method", default="auto", help="auto, vi, mpi, gs, pi")
    s.add_argument("--tol", type=float, default=1e-8, help="guaranteed bound on |v - v*|")
    s.add_argument("--show", type=int, default=20)
    s.add_argument("-o", "--output", help="write values and policy (.npz)")
    v = sub.add_parser("verify", help="Theorem 3 report for a saved zig-zag or the built-in examples; "
                       "--laws runs every law and theorem on generated cases")
    v.add_argument("zigzag", nargs="?")
    v.add_argument("--gamma", default="9/10")
    v.add_argument("--float", action="store_true", help="float mode (default: exact)")
    v.add_argument("--laws", action="store_true")
    v.add_argument("--cases", type=int, default=500, help="generated cases per law")
    v.add_argument("--seed", type=int, default=0)
    m = sub.add_parser("minimize", help="minimal quotient (bisimulation) of an MDP")
    m.add_argument("mdp")
    m.add_argument("-o", "--output", help="write the quotient morphism (.npz)")
    cv = sub.add_parser("convert", help="convert between .npz, .json, PRISM (.tra) and gym:ENV_ID")
    cv.add_argument("input")
    cv.add_argument("output")
    sub.add_parser("robosuite", help="discretized robosuite studies: catmdp robosuite --help")
    return p


COMMANDS = {"demo": cmd_demo, "check": cmd_check, "pushout": cmd_pushout, "solve": cmd_solve,
            "verify": cmd_verify, "minimize": cmd_minimize, "convert": cmd_convert}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["robosuite"]:  # the bridge parses its own arguments (and --help)
        from robosuite_bridge.cli import main as robo_main
        return int(robo_main(argv[1:]) or 0)
    args = parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except CatMDPError as exc:
        print(f"catmdp {args.command}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return BAD_INPUT
    except (OSError, ImportError) as exc:
        print(f"catmdp {args.command}: error: {exc}", file=sys.stderr)
        return BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
