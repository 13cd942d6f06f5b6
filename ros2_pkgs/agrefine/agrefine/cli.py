"""The ``agrefine`` command line.

Core commands: ``solve``, ``simulate``, ``certify``, ``keys init``. Other packages add commands through the
entry-point group ``agrefine.commands`` (``agrefine_ros`` adds ``node``, ``launch``, ``topic``, ``demo``,
``testbed``, ``bag``; ``agrefine_sim`` adds ``generate``), so this package imports no ROS code and works
without it; asking for a command whose package (or rclpy) is not installed is a one-line user error.

Exit status (:mod:`agrefine.exit_status`): 0 success; 1 a result that is not a success (a subsystem failed, no
composed controller, a violation, an uncertified entry); 2 a user error (bad file or arguments, an output file
that cannot be written). Output files are written whole or not at all (:func:`agrefine.io.output_files.write_files`).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .errors import OutsideGuarantee, ProblemError

__all__ = ["main"]

#: Commands other packages add: command -> (distribution, its directory in a clone).
_PLUGIN_HOMES = {**dict.fromkeys(("node", "launch", "topic", "service", "demo", "testbed", "bag"),
                                 ("agrefine_ros", "ros2_pkgs/agrefine_ros")),
                 "generate": ("agrefine_sim", "sim")}


# Nothing here imports numpy at import time (agrefine.problem.validation does): a plug-in command such as
# `agrefine demo` starts its work sooner.
def _plugins() -> dict:
    from importlib.metadata import entry_points  # slow to import: not for the core commands (main)
    return {ep.name: ep for ep in entry_points(group="agrefine.commands")}


def _run_plugin(name, ep, argv) -> int:
    try:
        return int(ep.load()(argv) or 0)
    except ProblemError as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
    except ModuleNotFoundError as exc:
        if exc.name != "rclpy":
            raise
        print(f"agrefine: error: '{name}' needs rclpy (the ROS 2 Jazzy wheels of requirements.txt), "
              "which is not installed", file=sys.stderr)
    return 2


def _progress_printer(stream=sys.stderr):
    def show(event):
        kind = event.get("event")
        if kind == "refine":
            print(f"  {event['subsystem']}: refine plan step {event['k']} -> {event['symbols']} symbols "
                  f"({event['evaluations']} evaluations so far)", file=stream, flush=True)
        elif kind == "refine_inputs":
            print(f"  {event['subsystem']}: refine the inputs of plan step {event['k']} -> {event['inputs']} inputs "
                  f"({event['evaluations']} evaluations so far)", file=stream, flush=True)
        elif kind == "plan":
            print(f"plan {event['number']} ({event['steps']} steps; {event['change']}):", file=stream, flush=True)
        elif kind == "plan_done":
            extra = f": {event['reason']}" if event.get("reason") else ""
            print(f"plan {event['number']}: {event['status']}{extra}", file=stream, flush=True)
        elif kind == "done":
            extra = f": {event['reason']}" if event.get("reason") else ""
            print(f"  {event['subsystem']}: {event['status']} after {event['refinements']} refinements, "
                  f"{event['evaluations']} evaluations, {event['seconds']:.2f} s{extra}", file=stream, flush=True)
    return show


def _fmt_counts(summary, positions):
    return " ".join(f"{summary['valid_symbols'][k]}/{summary['symbols'][k]}" for k in positions)


def print_table(problem, summaries, stream=sys.stdout):
    """The per-subsystem table of ``solve``; a lasso plan adds the fixed-point passes round its cycle."""
    plan = problem.plan
    positions = plan.controlled
    which = f"k=0..{positions[-1]}" + (f", cycle {plan.cycle_start}..{positions[-1]}" if plan.lasso else "")
    counts = max(28, max((len(_fmt_counts(s, positions)) for s in summaries), default=0))
    head = f"{'subsystem':<10} {'status':<7} {'refinement sequence (plan steps k)':<36} " \
           f"{'valid/total symbols, ' + which:<{counts}} {'evals':>7} {'seconds':>8}" + \
           (f" {'passes':>6}" if plan.lasso else "")
    print(head, file=stream)
    print("-" * len(head), file=stream)
    for s in summaries:
        seq = " ".join(map(str, s["refinement_sequence"])) or "-"
        passes = f" {s['fixed_point_passes']:>6}" if plan.lasso else ""
        print(f"{s['name']:<10} {s['status']:<7} {seq:<36} {_fmt_counts(s, positions):<{counts}} {s['evaluations']:>7} "
              f"{s['seconds']:>8.3f}{passes}", file=stream)


def cmd_solve(args) -> int:
    from .budget import work_done
    from .composition import region_phrase
    from .work_estimate import check_work
    from .io.output_files import write_files
    from .io.plots import plot_partitions
    from .problem import load_problem
    from .reach import reach_method
    from .solve import solve_problem
    from .trust.modules import trusted_modules
    from .wire import controller_document, dumps

    problem = load_problem(args.config, trusted=trusted_modules(args.trust_module), budget=args.budget)
    check_work(problem, args.budget)
    method = reach_method(problem)
    how = " (auto)" if problem.reach.method == "auto" else ""
    plan = problem.plan
    if plan is None:
        shape = f"a specification: plans derived, at most {problem.spec.max_plans} refined"
    else:
        shape = (f"a lasso plan: prefix of {plan.cycle_start}, cycle of {len(plan) - plan.cycle_start} cells"
                 if plan.lasso else f"plan of {len(plan)} cells")
    print(f"agrefine: solving {problem.name} ({len(problem.subsystems)} subsystems, {shape}, problem "
          f"{problem.hash[:12]}, reach method {method}{how})", file=sys.stderr, flush=True)
    progress = None if args.quiet else _progress_printer()
    if args.profile:
        out, profile = _profiled(lambda: solve_problem(problem, progress=progress))
    else:
        out = solve_problem(problem, progress=progress)
    summaries = [r.summary() for r in out["results"]]
    search = out.get("plans")
    if search is not None:
        print_plans(search)
    if out["results"]:
        print_table(out["problem"] or out["results"][-1].problem, summaries)
    total = sum(s["evaluations"] for s in summaries)
    region = out["guaranteed_region"]
    if region is not None:
        empty = " (empty: the valid sets of subsystems sharing states do not overlap)" if not region["count"] else ""
        print(f"guaranteed region V_1^0 ⋒ … ⋒ V_m^0: {region_phrase(out['composed'])}{empty}")
    else:
        print(f"guaranteed region: none ({out['composition_error']})")
    print(f"total: {total} reach evaluations, {out['seconds']:.2f} s")
    if args.profile:
        print("where the time went: " + ", ".join(f"{k} {v:.3f} s ({100 * v / max(profile['total'], 1e-12):.0f}%)"
                                                for k, v in profile.items() if k != "total"))
    texts = {}  # controller files and --json: all written, or none
    if args.controllers:
        texts.update({Path(args.controllers) / f"{res.name}.json": dumps(controller_document(res), indent=1)
                      for res in out["results"]})
    if args.json:
        doc = {"problem": {"name": problem.name, "hash": problem.hash, "file": problem.source},
               "subsystems": summaries, "total_evaluations": total, "seconds": round(out["seconds"], 4),
               "guaranteed_region": region, "composition_error": out["composition_error"]}
        if search is not None:
            doc["plans"] = search.summary()
            doc["plan"] = out["problem"].plan.document() if out["problem"] is not None else None
        texts[Path(args.json)] = json.dumps(doc, indent=1)
    work_done()  # the files are written whole, not cut by the time budget
    write_files(texts)
    if args.controllers:
        print(f"controller files written to {args.controllers}/", file=sys.stderr)
    if args.plots:
        for ctrl in out["controllers"]:
            plot_partitions(ctrl, Path(args.plots) / f"partition_{ctrl.name}.png", problem.system)
        print(f"partition plots written to {args.plots}/", file=sys.stderr)
    solved = bool(summaries) and all(s["status"] == "solved" for s in summaries)
    if search is not None:
        solved = solved and search.planned is not None
    return 0 if solved and region is not None and region["count"] > 0 else 1


def _cells_text(plan) -> str:
    """A plan's cells, one ``lo`` corner per position (``|`` before the cycle of a lasso)."""
    parts = []
    for k, cell in enumerate(plan):
        if plan.lasso and k == plan.cycle_start:
            parts.append("|")
        parts.append("(" + ",".join(f"{v:g}" for v in cell.lo) + ")")
    return " ".join(parts)


def print_plans(search, stream=sys.stdout):
    """The plan search of a specification: every candidate taken, why it failed, which succeeded."""
    print(f"plan search: {len(search.tried)} plans refined, {search.skipped} skipped, "
          f"{search.coarse_evaluations} reach sets of whole cells (coarse abstraction)", file=stream)
    for a in search.attempts:
        label = f"plan {a.number}" if a.number else "skipped"
        why = f": {a.reason}" if a.reason else ""
        print(f"  {label:<8} {a.steps:>3} steps ({a.change}) {a.status}{why}", file=stream)
    if search.planned is not None:
        plan = search.planned.plan
        won = next(a for a in search.attempts if a.status == "solved")
        print(f"plan {won.number} succeeded; cells (lower corners; '|': the cycle starts): {_cells_text(plan)}",
              file=stream)
    else:
        print(f"no plan found: {search.reason}", file=stream)


def _profiled(fn):
    """Run ``fn`` under cProfile; split its time into reach, containment and bookkeeping."""
    import cProfile
    import pstats

    prof = cProfile.Profile()
    result = prof.runcall(fn)
    stats = pstats.Stats(prof).stats
    def cumulative(match):
        return sum(v[3] for k, v in stats.items() if match(k))
    total = max(v[3] for v in stats.values())
    reach = cumulative(lambda k: k[0].endswith("obligations.py") and k[2] == "__call__")
    contain = cumulative(lambda k: k[0].endswith("boxes.py") and k[2] in ("contains", "__init__"))
    return result, {"reach": reach, "containment": contain, "bookkeeping": total - reach - contain, "total": total}


def _read_controllers(problem, directory):
    """The controller file of each subsystem in ``directory``, checked to be of it and of ``problem``."""
    from .controller import read_controller
    from .errors import ControllerFileError

    ctrls = []
    for sub in problem.subsystems:
        path = Path(directory) / f"{sub.name}.json"
        ctrl = read_controller(path, problem.hash)
        if ctrl.name != sub.name:
            raise ControllerFileError(f"{path}: holds the controller of {ctrl.name!r}, not of {sub.name!r}")
        ctrls.append(ctrl)
    return ctrls


def _composed_for(args, problem):
    """The composed controller (from ``--controllers`` or a solve), or ``None`` (reported) if none exists."""
    from .work_estimate import check_work
    from .composition import ComposedController
    from .solve import solve_problem

    if getattr(args, "controllers", None):
        ctrls = _read_controllers(problem, args.controllers)
        return ComposedController(ctrls), _along_files(problem, ctrls)
    check_work(problem, args.budget)
    print("agrefine: solving first (pass --controllers DIR to use controller files)", file=sys.stderr)
    out = solve_problem(problem)
    if out["composed"] is None:
        print(f"agrefine: no composed controller to simulate: {out['composition_error']}", file=sys.stderr)
    return out["composed"], out["problem"]


def _along_files(problem, ctrls):
    """``problem`` along the plan of its controller files: a specification's plan is the one the files hold
    (the same in every file, and satisfying the specification: :class:`ProblemError` otherwise)."""
    if problem.plan is not None:
        return problem
    plans = {c.plan for c in ctrls}
    if len(plans) != 1:
        raise ProblemError("the controller files hold different plans")
    return problem.with_plan(plans.pop())


def cmd_simulate(args) -> int:
    from .budget import work_done
    from .work_estimate import check_simulation
    from .closed_loop import closed_loop, default_steps
    from .io.output_files import write_files
    from .io.plots import plot_trajectories
    from .problem import load_problem
    from .trust.modules import trusted_modules

    def closed_loop_budget(problem):  # the steps asked, and the closed loop's work within the budget
        plan = problem.plan
        if args.steps is not None and not plan.lasso and args.steps > plan.horizon:
            raise ProblemError(f"--steps {args.steps}: the plan ends at step {plan.horizon}")
        steps = default_steps(plan) if args.steps is None else args.steps
        check_simulation(problem, args.budget, args.runs, steps, args.pieces, args.substeps)

    problem = load_problem(args.config, trusted=trusted_modules(args.trust_module), budget=args.budget)
    if problem.plan is not None:  # before solving (a specification's plan is known once solved)
        closed_loop_budget(problem)
    composed, problem = _composed_for(args, problem)
    if composed is None:
        return 1
    closed_loop_budget(problem)
    plan = problem.plan
    t0 = time.perf_counter()
    res = closed_loop(problem, composed, runs=args.runs, seed=args.seed, pieces=args.pieces, substeps=args.substeps,
                      steps=args.steps)
    secs = time.perf_counter() - t0
    counts = {s: res["scenarios"].count(s) for s in dict.fromkeys(res["scenarios"])}
    print(f"closed loop: {res['runs']} runs of the true {problem.system.n}-D plant over {res['steps']} periods "
          f"(seed {args.seed}; disturbances {', '.join(f'{k} x{v}' for k, v in counts.items())}), {secs:.2f} s")
    unit = problem.system.unit  # None: mixed or unknown, named below
    if plan.lasso:  # per plan position: the steps of every pass of the cycle together
        violations = {}
        for k, v in res["violations_per_step"].items():
            violations[plan.position(k)] = violations.get(plan.position(k), 0) + v
        steps, label = range(len(plan)), f"position (cycle {plan.cycle_start}..{len(plan) - 1})"
        rows = ((label, steps, ">8"), ("violations", violations, ">8"),
                (f"worst margin {unit or '*'}", res["worst_margin_per_position"], ">8.4f"))
    else:
        steps = range(res["steps"] + 1)
        rows = (("step k", steps, ">8"), ("violations", res["violations_per_step"], ">8"),
                (f"worst margin {unit or '*'}", res["worst_margin_per_step"], ">8.4f"))
    width = max(16, len(rows[0][0]) + 1)
    for label, row, fmt in rows:
        print(f"{label:<{width}}" + " ".join(f"{row[k]:{fmt}}" if k in row else f"{'-':>8}" for k in steps))
    if unit is None:
        print(f"* margins in model units ({problem.system.units_text()})")
    print(f"runs violating the plan: {res['violations']}, outside the guarantee: {res['outside_guarantee']}, "
          f"worst margin to the plan cells: {res['worst_margin']:.4f}")
    per_run = res["cost"]["per_run"]
    print(f"closed-loop cost Σ_k Σ_j w_j|u_j| (controller.choice: {problem.controller.choice}): total "
          f"{res['cost']['total']:.4f}, per run mean {res['cost']['total'] / len(per_run):.4f}, "
          f"min {min(per_run):.4f}, max {max(per_run):.4f}")
    if args.plots:
        path = plot_trajectories(problem, res["times"], res["trajectories"], Path(args.plots) / "closed_loop.png",
                                 title=f"{problem.name} closed loop")
        print(f"trajectory plot written to {path}", file=sys.stderr)
    if args.json:
        doc = {k: v for k, v in res.items() if k not in ("times", "trajectories")}
        doc["problem"] = {"name": problem.name, "hash": problem.hash}
        work_done()
        write_files({Path(args.json): json.dumps(doc, indent=1)})
    return 0 if res["violations"] == 0 else 1


def cmd_certify(args) -> int:
    from .certify import certify_controller
    from .controller import read_controller
    from .problem import load_problem
    from .trust.modules import trusted_modules

    problem = load_problem(args.config, trusted=trusted_modules(args.trust_module), budget=args.budget)
    bad = 0
    spec_problem = problem
    for sub in problem.subsystems:
        path = Path(args.controllers) / f"{sub.name}.json"
        ctrl = read_controller(path)
        if ctrl.name != sub.name:  # e.g. a copy of another subsystem's file: certifies nothing of sub
            print(f"{sub.name}: {path} holds the controller of {ctrl.name!r}: NOT certified")
            bad += 1
            continue
        if spec_problem.spec is not None:  # a specification's plan: the file's, if it satisfies the spec
            why = spec_problem.spec.violation(ctrl.plan, spec_problem.grid)
            if why is not None:
                print(f"{sub.name}: {path}: NOT certified: its plan does not satisfy the specification: {why}")
                bad += 1
                continue
            if problem.plan is not None and ctrl.plan != problem.plan:
                print(f"{sub.name}: {path}: NOT certified: its plan differs from the other files' "
                      "(the subsystems must share one plan)")
                bad += 1
                continue
            problem = spec_problem.with_plan(ctrl.plan)
        cert = certify_controller(problem, ctrl)
        if cert.refused is not None:  # a bound of the problem, or a hostile document: one line
            print(f"{sub.name}: {path}: NOT certified: refused: {cert.refused}")
            bad += 1
            continue
        state = "certified" if cert.ok else f"NOT certified ({cert.failed} failures)"
        print(f"{sub.name}: {cert.checked} valid entries re-checked with {cert.evaluations} reach evaluations: "
              f"{state}")
        for f in cert.failures[:10]:
            print(f"    {f}")
        if ctrl.status != "solved":
            print(f"    status is {ctrl.status!r}: {ctrl.reason}")
            bad += 1
        bad += 0 if cert.ok else 1
    print("all controller entries certified" if bad == 0 else f"{bad} controller file(s) not certified")
    return 0 if bad == 0 else 1


def _count(lo: int, hi: int):
    """Argparse type: an integer in ``lo..hi``."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in {lo}..{hi}, got {value}")
        return value
    return parse


def _trust_option(parser):
    parser.add_argument("--trust-module", metavar="MODULE", action="append", default=[],
                        help="let the problem file's system.model come from MODULE (and its submodules); "
                             "problem files run the code they name (also: $AGREFINE_TRUSTED_MODULES)")


def _budget_option(parser):
    parser.add_argument("--budget", metavar="SPEC", default=None,
                        help="the work, time and memory this command may use: N (work, state-steps) or "
                             "work=N,seconds=S,memory=M,file=F (M, F in bytes, MiB or GiB; default work=2e10,"
                             "seconds=3600,memory=4GiB,file=1MiB; also: $AGREFINE_BUDGET; docs/bad-input.md#budget)")


def cmd_keys_init(args) -> int:
    from .problem import load_problem
    from .trust.signing import init_keystore, keystore_principals

    problem = load_problem(args.problem)
    names = keystore_principals(s.name for s in problem.subsystems)
    path = init_keystore(args.directory, names, overwrite=args.overwrite)
    print(f"keystore {path}: Ed25519 keys of {', '.join(names)} (problem {problem.name}); copy "
          f"public/ and manifest.json to every host, private/<name>.key only to the host of <name>")
    return 0


def build_parser(plugins=None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="agrefine", description="Compositional abstraction refinement "
                                     "for control synthesis (Meyer & Dimarogonas).")
    subs = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = subs.add_parser("solve", help="refine every subsystem, compose, report")
    p.add_argument("config", help="problem file (YAML)")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument("--controllers", metavar="DIR", help="write one controller file per subsystem")
    p.add_argument("--plots", metavar="DIR", help="write partition plots (PNG)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--profile", action="store_true", help="print where the time went (reach, containment, bookkeeping)")
    _trust_option(p)
    _budget_option(p)
    p.set_defaults(func=cmd_solve)
    p = subs.add_parser("simulate", help="closed loop of the true plant under the composed controller")
    p.add_argument("config")
    p.add_argument("--runs", type=_count(1, 10**6), required=True)
    p.add_argument("--seed", type=_count(0, 2**32 - 1), default=0)
    p.add_argument("--controllers", metavar="DIR", help="use these controller files instead of solving")
    p.add_argument("--pieces", type=_count(1, 1000), default=12, help="disturbance pieces per sampling period")
    p.add_argument("--steps", type=_count(1, 10**6), default=None,
                   help="the last plan step to run to (default: r of a finite plan; a lasso's prefix and 10 cycles)")
    p.add_argument("--substeps", type=_count(1, 1000), default=10, help="RK4 steps per piece")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--plots", metavar="DIR")
    _trust_option(p)
    _budget_option(p)
    p.set_defaults(func=cmd_simulate)
    p = subs.add_parser("certify", help="re-check controller files with the sound operator")
    p.add_argument("config")
    p.add_argument("--controllers", metavar="DIR", required=True)
    _trust_option(p)
    _budget_option(p)
    p.set_defaults(func=cmd_certify)
    p = subs.add_parser("keys", help="keystores of the signed ROS messages")
    keys = p.add_subparsers(dest="keys_command", metavar="ACTION", required=True)
    p = keys.add_parser("init", help="make a keystore: one Ed25519 key per subsystem, coordinator, simulator")
    p.add_argument("directory", help="keystore directory (must not exist, or be empty)")
    p.add_argument("--problem", required=True, metavar="FILE", help="problem file (its subsystems are principals)")
    p.add_argument("--overwrite", action="store_true", help="replace every key of an existing keystore")
    p.set_defaults(func=cmd_keys_init)
    for name, ep in sorted((plugins or {}).items()):
        subs.add_parser(name, help=f"(from {ep.value.split(':')[0].split('.')[0]}) run 'agrefine {name} -h'",
                        add_help=False)
    return parser


def main(argv=None) -> int:
    """``agrefine SUBCOMMAND ...``: the exit status (0 success, 2 bad input; ``agrefine --help``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    plugins = None if argv and argv[0] in ("solve", "simulate", "certify", "keys") else _plugins()
    if argv and plugins and argv[0] in plugins:
        return _run_plugin(argv[0], plugins[argv[0]], argv[1:])
    if argv and argv[0] in _PLUGIN_HOMES:
        dist, where = _PLUGIN_HOMES[argv[0]]
        print(f"agrefine: error: '{argv[0]}' comes with the {dist} package, which is not installed "
              f"(from a clone: pip install -e {where})", file=sys.stderr)
        return 2
    parser = build_parser(plugins)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        if hasattr(args, "budget"):  # solve, simulate, certify: the whole command within its budget
            from .budget import budget_from, running

            args.budget = budget_from(args.budget)
            with running(args.budget):
                return args.func(args)
        return args.func(args)
    except (ProblemError, OutsideGuarantee) as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("agrefine: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
