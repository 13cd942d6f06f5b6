"""The budget of a command (agrefine.budget): the work estimate refused before anything runs, the time and
memory budgets while it runs, each ending with one line naming the budget and how to raise it (exit 2).

The estimate refusals of problem files are rows of tests/agrefine/test_hostile_problems.py; here: the running
budgets (small budgets, so each test is fast), the closed loop's estimate, the shipped problems within the
default, and the budget's syntax.
"""
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agrefine.budget import DEFAULT_WORK, Budget, budget_from
from agrefine.work_estimate import check_work, model_check_work, refinement_work
from agrefine.errors import BudgetError, ProblemError
from agrefine.problem import load_problem
from agrefine.refinement import refine

ROOT = Path(__file__).resolve().parents[2]
TABLE = (ROOT / "docs" / "bad-input.md").read_text()
CONFIGS = sorted(p for p in (ROOT / "config").glob("*.yaml") if not p.name.endswith(".launch.yaml"))


def agrefine(*args, cwd, env=None):
    """``(exit status, stderr, seconds)`` of the CLI in a child process (no budget in its environment)."""
    env = {**{k: v for k, v in os.environ.items() if k != "AGREFINE_BUDGET"}, **(env or {})}
    env["OPENBLAS_NUM_THREADS"] = "1"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "agrefine.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.returncode, proc.stderr, time.monotonic() - t0


def row(what, message):
    assert f"| {what} | `{message}` |" in TABLE


def test_the_memory_budget_ends_a_7_gb_model_with_one_line(tmp_path):
    """A model factory that allocates a 7.2 GB matrix (what the building model did for 30 000 rooms, when it
    built its matrices dense) is ended by the memory budget with one line, before anything is written."""
    (tmp_path / "greedy.py").write_text(
        "import numpy as np\nfrom agrefine_sim.building import building\n\n"
        "def make(**kw):\n    np.ones((30000, 30000))  # 7.2 GB\n    return building(**kw)\n")
    text = (ROOT / "config/building8.yaml").read_text().replace("agrefine_sim.building:building", "greedy:make")
    (tmp_path / "p.yaml").write_text(text)
    code, err, seconds = agrefine("solve", "p.yaml", "--quiet", "--budget", "memory=1GiB", "--controllers", "out",
                                  "--trust-module", "greedy", cwd=tmp_path, env={"PYTHONPATH": str(tmp_path)})
    message = "memory budget of 1 GiB exhausted; raise it with --budget memory=2GiB (or AGREFINE_BUDGET)"
    assert (code, err) == (2, f"agrefine: error: {message}\n")
    assert seconds < 30 and not (tmp_path / "out").exists()
    row("a model that allocates 7.2 GB, `--budget memory=1GiB`", message)


def test_30000_rooms_in_200_kb_are_one_line_within_a_small_memory_budget(tmp_path):
    """30 000 rooms in a 200 KB file: the building model stays sparse (it used to allocate 7.2 GB per matrix),
    and the plan of 8 rooms is refused in one bounded line."""
    rooms = ", ".join(str(i) for i in range(1, 30001))
    text = (ROOT / "config/building8.yaml").read_text().replace("rooms: [1, 2, 3, 4, 5, 6, 7, 8]", f"rooms: [{rooms}]")
    (tmp_path / "p.yaml").write_text(text)
    assert (tmp_path / "p.yaml").stat().st_size < 250_000
    code, err, seconds = agrefine("solve", "p.yaml", "--quiet", "--budget", "memory=1GiB", cwd=tmp_path)
    message = "p.yaml: plan[0]: missing interval for T9, T10, T11, T12, T13, T14, T15, T16, … (29992 states)"
    assert (code, err) == (2, f"agrefine: error: {message}\n") and seconds < 30
    row("30 000 rooms in 200 KB, `--budget memory=1GiB`", message)


def test_the_time_budget_ends_a_solve_with_one_line(tmp_path):
    code, err, seconds = agrefine("solve", str(ROOT / "config/robots3.yaml"), "--quiet", "--budget", "seconds=1",
                                  "--controllers", "out", "--json", "out.json", cwd=tmp_path)
    message = "time budget of 1 s exhausted; raise it with --budget seconds=2 (or AGREFINE_BUDGET)"
    assert (code, err.splitlines()[-1]) == (2, f"agrefine: error: {message}")
    assert seconds < 15  # robots3 takes about 8 s; the first second ends it
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.json").exists()
    row("`solve config/robots3.yaml --budget seconds=1`", message)


def test_the_closed_loop_is_estimated_before_it_starts(tmp_path):
    (tmp_path / "bad.yaml").write_bytes((ROOT / "config/robots3_hold.yaml").read_bytes())
    code, err, seconds = agrefine("simulate", "bad.yaml", "--runs", "1000000", "--steps", "1000000", cwd=tmp_path)
    message = ("bad.yaml: the closed loop may take up to 1.08e+15 state-steps (1000000 × 1000000 × 12 × 10 × 9: "
               "runs × steps × pieces × substeps × states), more than the work budget of 2e+10; raise it with "
               "--budget work=1.1e15 (or AGREFINE_BUDGET)")
    assert (code, err) == (2, f"agrefine: error: {message}\n")
    assert seconds < 10  # loading only: nothing is solved first
    row("`simulate --runs 1000000 --steps 1000000` of a lasso plan", message)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_every_shipped_problem_fits_the_default_budget(path):
    problem = load_problem(path)
    work = check_work(problem, budget_from(environ={}))
    assert 0 < work <= DEFAULT_WORK / 10  # with a margin of 10x
    assert work == sum(refinement_work(problem, s)[0] for s in problem.subsystems) + model_check_work(problem)


def test_the_estimate_counts_the_worst_case_of_each_factor():
    problem = load_problem(ROOT / "config/building8.yaml")
    assert refinement_work(problem, problem.subsystem("S2")) == (4 * 256 * 81 * 8 * 10, "4 × 256 × 81 × 8 × 10")
    checks = 2 * (8 + 8 + 4) * 2000 * 8 / 4  # central differences in 20 variables at 2000 points, 8 states
    assert model_check_work(problem) == checks
    with pytest.raises(BudgetError, match=r"^.*building8.yaml: refining S2 may take up to 6.8e\+06 state-steps "
                                          r"\(4 × 256 × 81 × 8 × 10; the model's sign check: 1.6e\+05\), more than "
                                          r"the work budget of 1e\+06; raise it with --budget work=6.8e6 "
                                          r"\(or AGREFINE_BUDGET\)$"):
        check_work(problem, Budget(work=1e6), ["S2"])
    assert check_work(problem, Budget(work=1e6), ["S4"]) == 4 * 256 * 5 * 8 * 10 + checks


def test_a_specification_counts_every_candidate_plan_at_its_longest():
    problem = load_problem(ROOT / "config/building8_spec.yaml")
    assert problem.plan is None and (problem.spec.max_plans, problem.spec.horizon) == (8, 12)
    assert refinement_work(problem, problem.subsystem("S1")) == (
        8 * 13 * 1024 * 25 * 8 * 10, "8 candidate plans × 13 × 1024 × 25 × 8 × 10")


def test_input_refinement_and_min_cost_count_the_inputs_they_may_add():
    from dataclasses import replace

    problem = load_problem(ROOT / "config/building8.yaml")
    joint = replace(problem, refinement=replace(problem.refinement, refine_inputs=True))
    assert refinement_work(joint, joint.subsystem("S2"))[1] == "4 × 256 × 16641 × 8 × 10"  # (8·2^4 + 1)^2
    cheapest = replace(problem, controller=replace(problem.controller, choice="min_cost"))
    assert refinement_work(cheapest, cheapest.subsystem("S2"))[1] == "4 × 256 × 89 × 8 × 10"  # 81 + 4 × 2


def test_a_refinement_in_a_thread_ends_at_its_deadline():
    """What a subsystem node runs: the time is checked between batches, the error ends the refinement."""
    from agrefine.budget import Deadline

    problem = load_problem(ROOT / "config/building8.yaml")
    deadline = Deadline(Budget(seconds=1e-9))
    with pytest.raises(BudgetError, match=r"^time budget of 1e-09 s exhausted; raise it with --budget seconds="):
        refine(problem, "S2", check=deadline.check)


def test_the_budget_is_the_users_not_the_files(tmp_path):
    text = (ROOT / "config/building8.yaml").read_text() + "budget: {work: 1e30}\n"
    (tmp_path / "p.yaml").write_text(text)
    with pytest.raises(ProblemError, match=r"problem: unknown key 'budget'"):
        load_problem(tmp_path / "p.yaml")


def test_the_time_budget_stops_where_the_work_is_done_and_restores_the_limits():
    import resource
    import signal

    from agrefine.budget import running, work_done

    before = resource.getrlimit(resource.RLIMIT_AS), signal.getsignal(signal.SIGALRM)
    with pytest.raises(BudgetError, match=r"^time budget of 0.2 s exhausted; raise it with --budget seconds=1 "):
        with running(Budget(seconds=0.2)):
            time.sleep(1)
    with running(Budget(seconds=0.2)):
        work_done()  # what follows (writing files whole) is not cut
        time.sleep(0.4)
    assert (resource.getrlimit(resource.RLIMIT_AS), signal.getsignal(signal.SIGALRM)) == before
    with pytest.raises(BudgetError, match=r"^memory budget of 64 MiB exhausted; raise it with --budget memory=128MiB"):
        with running(Budget(memory=64 * 2**20)):
            bytearray(256 * 2**20)
    assert resource.getrlimit(resource.RLIMIT_AS) == before[0]


@pytest.mark.parametrize("text, expected", [
    ("5e10", Budget(work=5e10)),
    ("work=5e10,seconds=60", Budget(work=5e10, seconds=60)),
    ("memory=8GiB, file=4MiB", Budget(memory=8 * 2**30, file=4 * 2**20)),
    ("memory=512M", Budget(memory=512 * 2**20)),
    ("memory=1073741824", Budget(memory=2**30)),
])
def test_budget_syntax(text, expected):
    assert Budget.parse(text, base=Budget()) == expected


@pytest.mark.parametrize("text, message", [
    ("cpu=1", "--budget: unknown budget 'cpu' (work=N, seconds=S, memory=M, file=F)"),
    ("work=inf", "--budget: work must be a positive finite number, got 'inf'"),
    ("seconds=0", "--budget: seconds must be a positive finite number, got '0'"),
    ("memory=4XB", "--budget: memory '4XB': expected bytes or a number of MiB or GiB"),
    ("work=lots", "--budget: work 'lots' is not a number"),
])
def test_bad_budgets_are_one_line_errors(text, message):
    with pytest.raises(ProblemError) as err:
        Budget.parse(text)
    assert str(err.value) == message


def test_every_reader_of_a_problem_file_takes_the_file_budget_of_the_environment(monkeypatch):
    """The coordinator and simulator nodes load the problem too: AGREFINE_BUDGET's file bound is theirs."""
    path = ROOT / "config/building8.yaml"
    monkeypatch.setenv("AGREFINE_BUDGET", "file=2KiB")
    with pytest.raises(ProblemError) as err:
        load_problem(path)
    assert str(err.value) == (f"{path}: {path.stat().st_size} bytes, larger than 2048; raise it with --budget "
                              "file=4KiB (or AGREFINE_BUDGET; nodes: 100000 per MiB)")
    monkeypatch.setenv("AGREFINE_BUDGET", "file=64KiB")  # and 6250 nodes
    assert load_problem(path).name == "building8"


def test_the_option_wins_over_the_environment():
    assert budget_from("work=3", {"AGREFINE_BUDGET": "work=5"}).work == 3
    assert budget_from(None, {"AGREFINE_BUDGET": "work=5"}).work == 5
    assert budget_from(None, {}).work == DEFAULT_WORK
    with pytest.raises(ProblemError, match="^AGREFINE_BUDGET: unknown budget 'x'"):
        budget_from(None, {"AGREFINE_BUDGET": "x=1"})
