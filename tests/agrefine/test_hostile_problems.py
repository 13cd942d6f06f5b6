"""Hostile or broken problem files: each is refused by ``agrefine solve`` with exit status 2 and
one line naming the file, the key and the reason, no traceback, nothing written, in bounded
time and memory (all rows run in one child process limited to 2 GiB of address space).

Every expected message is also the "Bad input" table of docs/bad-input.md (checked below).
"""
import json
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
from agrefine_sim.generate import building_problem, dump_problem

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "docs" / "bad-input.md").read_text()  # the table of docs/bad-input.md
BASE = (ROOT / "config" / "building8.yaml").read_bytes()
BOMB = b"".join(
    [b"name:\n  - &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n"]
    + [b"  - &a%d [%s]\n" % (i, b", ".join([b"*a%d" % (i - 1)] * 9)) for i in range(1, 10)])
MEMORY_LIMIT = 2 * 2**30
ROW_SECONDS = 30.0  # a hang guard (the hangs it catches ran for minutes), not a speed target


def edit(old: bytes, new: bytes) -> bytes:
    assert BASE.count(old) == 1, old
    return BASE.replace(old, new)


def with_spec(spec: bytes) -> bytes:
    """building8.yaml with ``spec: …`` in place of its plan."""
    head, rest = BASE.split(b"\nplan:\n")
    return head + b"\nspec: " + spec + b"\nsubsystems:" + rest.split(b"\nsubsystems:")[1]


CORNER = (b"{T1: [28, 30], T2: [28, 30], T3: [28, 30], T4: [28, 30], T5: [28, 30], T6: [28, 30], T7: [28, 30], "
          b"T8: [28, 30]}")


# (row id, file content, exact message after "agrefine: error: "); the file is bad.yaml in the cwd.
ROWS = [
    ("random bytes", random.Random(8).randbytes(4096),
     "bad.yaml: not UTF-8 at line 1 (byte 4)"),
    ("one non-UTF-8 byte", edit(b"description: 8-room", b"description: \xe9 8-room"),
     "bad.yaml: not UTF-8 at line 11 (byte 420)"),
    ("20 000-deep nesting", edit(b"name: building8\n", b"name: " + b"[" * 20000 + b"]" * 20000 + b"\n"),
     "bad.yaml: refused at line 10, column 38: nested more than 32 deep"),
    ("alias bomb in name", edit(b"name: building8\n", BOMB),
     "bad.yaml: refused at line 16, column 10: more than 100000 nodes (aliases expanded)"
     "; raise it with --budget file=2MiB (or AGREFINE_BUDGET; nodes: 100000 per MiB)"),
    ("50 MB list", b"name: [" + b"0, " * (50 * 2**20 // 3) + b"]\n",
     "bad.yaml: 52428807 bytes, larger than 1048576; raise it with --budget file=2MiB (or AGREFINE_BUDGET; "
     "nodes: 100000 per MiB)"),
    ("300 000 items within 1 MB", b"name: [" + b"0," * 300_000 + b"]\n",
     "bad.yaml: refused at line 1, column 200002: more than 100000 nodes (aliases expanded)"
     "; raise it with --budget file=2MiB (or AGREFINE_BUDGET; nodes: 100000 per MiB)"),
    ("duplicate key", BASE + b"name: again\n",
     "bad.yaml: malformed YAML at line 62, column 1: duplicate key 'name'"),
    ("object-building tag", edit(b"name: building8\n", b"name: !!python/object/apply:os.system [ls]\n"),
     "bad.yaml: malformed YAML at line 10, column 7: could not determine a constructor for the tag "
     "'tag:yaml.org,2002:python/object/apply:os.system'"),
    ("empty file", b"", "bad.yaml: the problem file is empty"),
    ("a list, not a mapping", b"- 1\n", "bad.yaml: problem: expected a mapping, got list"),
    ("model: os:system", edit(b"model: agrefine_sim.building:building", b"model: os:system"),
     "bad.yaml: system.model: module 'os' is not trusted (trusted: agrefine_sim.building, agrefine_sim.robots, "
     "agrefine_sim.dcdc); a problem file "
     "runs the code it names: trust a module with --trust-module os or AGREFINE_TRUSTED_MODULES"),
    ("model: a name imported into a trusted module",
     edit(b"model: agrefine_sim.building:building", b"model: agrefine_sim.building:System"),
     "bad.yaml: system.model: 'agrefine_sim.building:System' is not a model factory (a function or class "
     "defined in agrefine_sim.building)"),
    ("model: not callable", edit(b"model: agrefine_sim.building:building", b"model: agrefine_sim.building:KELVIN"),
     "bad.yaml: system.model: 'agrefine_sim.building:KELVIN' is not a model factory (a function or class "
     "defined in agrefine_sim.building)"),
    ("model: private name", edit(b"model: agrefine_sim.building:building", b"model: agrefine_sim.building:_x"),
     "bad.yaml: system.model: expected 'module:callable' with a public callable, got "
     "'agrefine_sim.building:_x'"),
    ("model factory raising (exterior_walls as a list)",
     edit(b"exterior_walls: {1: 2, 2: 2, 3: 1, 4: 1, 5: 1, 6: 1, 7: 2, 8: 2}", b"exterior_walls: [1, 2]"),
     "bad.yaml: system.params: agrefine_sim.building:building raised AttributeError: 'list' object has no "
     "attribute 'items'"),
    ("sampling_period: true", edit(b"sampling_period: 1800 ", b"sampling_period: true "),
     "bad.yaml: sampling_period: expected a number, got True"),
    ("sampling_period: .inf", edit(b"sampling_period: 1800 ", b"sampling_period: .inf "),
     "bad.yaml: sampling_period: must be finite, got inf"),
    ("zero-width U", edit(b"inputs: {lower: -1, upper: 0}", b"inputs: {lower: 0, upper: 0}"),
     "bad.yaml: inputs: upper must exceed lower (zero width for u1)"),
    ("a plan bound .nan", edit(b"- {T1: [28, 30], T2: [28, 30], T3: [28, 30], T4: [28, 30], T5: [28, 30], "
                               b"T6: [28, 30], T7: [28, 30]", b"- {T1: [.nan, 30], T2: [28, 30], T3: [28, 30], "
                               b"T4: [28, 30], T5: [28, 30], T6: [28, 30], T7: [28, 30]"),
     "bad.yaml: plan[0].T1: expected [lo, hi] of finite numbers, got [nan, 30]"),
    ("state_space.cells: 1000000", edit(b"cells: 5}", b"cells: 1000000}"),
     "bad.yaml: state_space.cells: at most 1000 per dimension"),
    ("sign_check_samples: 1e9",
     edit(b"  method: monotone\n", b"  method: monotone\n  sign_check_samples: 1000000000\n"),
     "bad.yaml: reach.sign_check_samples: at most 100000, got 1000000000"),
    ("rk4_steps: 1e9", edit(b"rk4_steps: 10 ", b"rk4_steps: 1000000000 "),
     "bad.yaml: reach.rk4_steps: at most 10000, got 1000000000"),
    ("reach.margin: .nan", edit(b"margin: 1.0e-5 ", b"margin: .nan "),
     "bad.yaml: reach.margin: must be a non-negative number"),
    ("input_values: 1e6 on a 2-D subsystem", edit(b"inputs: [u1, u3], input_values: 5}",
                                                  b"inputs: [u1, u3], input_values: 1000000}"),
     "bad.yaml: subsystems.S1.input_values: 1000000 x 1000000 input values, more than 1000000"),
    ("split: 1000", edit(b"  split: 2 ", b"  split: 1000 "),
     "bad.yaml: refinement.split: at most 16, got 1000"),
    ("max_depth: 1000", edit(b"  max_depth: 4 ", b"  max_depth: 1000 "),
     "bad.yaml: refinement.max_depth: at most 16, got 1000"),
    ("max_depth: 16 on 2-D subsystems", edit(b"  max_depth: 4 ", b"  max_depth: 16 "),
     "bad.yaml: refinement: split 2 and max_depth 16 allow 2^32 symbols per plan step of S1 (2 states), "
     "more than 65536"),
    ("subsystem name ../../x", edit(b"{name: S1,", b"{name: ../../x,"),
     "bad.yaml: subsystems[0].name: '../../x' is not a name (a letter, then letters, digits or _, "
     "at most 64 characters)"),
    ("subsystem name a number", edit(b"{name: S1,", b"{name: 1,"),
     "bad.yaml: subsystems[0].name: 1 is not a name (a letter, then letters, digits or _, at most 64 characters)"),
    ("problem name a mapping", edit(b"name: building8\n", b"name: {a: 1}\n"),
     "bad.yaml: name: expected a printable string of 1 to 64 characters, got {'a': 1}"),
    ("input_values: 1e6 for S4 (the work budget)",
     edit(b"inputs: [u2],     input_values: 5}", b"inputs: [u2],     input_values: 1000000}"),
     "bad.yaml: refining 5 subsystems may take up to 8.19e+10 state-steps (the largest, S4: 4 × 256 × 1000000 "
     "× 8 × 10), more than the work budget of 2e+10; raise it with --budget work=8.2e10 (or AGREFINE_BUDGET)"),
    ("a 512-room generated building (the work budget)", lambda: dump_problem(building_problem(512)).encode(),
     "bad.yaml: refining 320 subsystems may take up to 4.73e+10 state-steps (the largest, B1S2: 4 × 256 × 81 "
     "× 512 × 10), more than the work budget of 2e+10; raise it with --budget work=4.8e10 (or AGREFINE_BUDGET)"),
    ("a plan of 2000 cells", edit(b"plan:\n", b"plan:\n" + b"  - {T1: [28, 30], T2: [28, 30], T3: [28, 30], "
                                  b"T4: [28, 30], T5: [28, 30], T6: [28, 30], T7: [28, 30], T8: [28, 30]}\n" * 2000),
     "bad.yaml: plan: expected a list of 2 to 1000 cells (σ^0 … σ^r), or {prefix: [cells], cycle: [cells]}"),
    ("plan: and spec: both",
     edit(b"subsystems:", b"spec: {start: " + CORNER + b", reach: {T1: [20, 22]}}\nsubsystems:"),
     "bad.yaml: give exactly one of 'plan' (the cells to visit) and 'spec' (a specification the plan is derived from)"),
    ("spec: a target off the state space", with_spec(b"{start: " + CORNER + b", reach: {T1: [31, 32]}}"),
     "bad.yaml: spec.reach: [31, 32] for T1 is outside the state space [20, 30]"),
    ("spec: the target inside an obstacle",
     with_spec(b"{start: " + CORNER + b", reach: {T1: [20, 22]}, avoid: [{T1: [19, 23]}]}"),
     "bad.yaml: spec.reach: the target lies inside the obstacle spec.avoid[0]"),
    ("spec: the start meets an obstacle",
     with_spec(b"{start: " + CORNER + b", reach: {T1: [20, 22]}, avoid: [{T1: [29, 31]}]}"),
     "bad.yaml: spec.start: meets the obstacle spec.avoid[0]"),
    ("spec: no cell inside the target", with_spec(b"{start: " + CORNER + b", reach: {T1: [20, 21]}}"),
     "bad.yaml: spec.reach: no cell of the grid lies inside the target in T1 ([20, 21]; cell boundaries "
     "20, 22, 24, 26, 28, 30)"),
    ("spec.max_plans: 1e6", with_spec(b"{start: " + CORNER + b", reach: {T1: [20, 22]}, max_plans: 1000000}"),
     "bad.yaml: spec.max_plans: expected an integer 1 … 100, got 1000000"),
]


CHILD = r"""
import contextlib, io, json, resource, sys, time
resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))
from agrefine.cli import main
out = {}
for i, data in enumerate(json.loads(sys.stdin.read())):
    open("bad.yaml", "wb").write(bytes.fromhex(data))
    err, t0 = io.StringIO(), time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["solve", "bad.yaml", "--quiet", "--controllers", "out", "--json", "out/solve.json"])
    except BaseException as exc:
        code = f"escaped {type(exc).__name__}: {exc}"[:300]
    out[i] = {"code": code, "stderr": err.getvalue(), "seconds": time.perf_counter() - t0}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """``{row id: {code, stderr, seconds}}`` of ``agrefine solve bad.yaml`` for every row."""
    cwd = tmp_path_factory.mktemp("hostile")
    env = {k: v for k, v in os.environ.items() if k not in ("AGREFINE_TRUSTED_MODULES", "AGREFINE_BUDGET")}
    env["OPENBLAS_NUM_THREADS"] = "1"
    files = [(data() if callable(data) else data).hex() for _, data, _ in ROWS]  # a callable: made only here
    proc = subprocess.run([sys.executable, "-c", CHILD.replace("MEMORY_BYTES", str(MEMORY_LIMIT))], cwd=cwd, env=env,
                          input=json.dumps(files), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = json.loads(proc.stdout)
    assert not (cwd / "out").exists()  # nothing written, by any row
    return {row[0]: results[str(i)] for i, row in enumerate(ROWS)}


@pytest.mark.xdist_group("hostile_refusals")  # one worker runs the fixture's child, once
@pytest.mark.parametrize("row, data, message", ROWS, ids=[r[0] for r in ROWS])
def test_refused_with_one_line(refusals, row, data, message):
    got = refusals[row]
    assert got["code"] == 2, got
    assert got["stderr"] == f"agrefine: error: {message}\n"
    assert got["seconds"] < ROW_SECONDS


@pytest.mark.parametrize("row, data, message", ROWS, ids=[r[0] for r in ROWS])
def test_the_readme_table_shows_the_message(row, data, message):
    assert f"| {row} | `{message}` |" in README


# --- other commands and outputs ---------------------------------------------------------------

def agrefine(*args, cwd, env=None):
    """``(exit status, stdout, stderr)`` of the CLI in a child process."""
    full = {k: v for k, v in os.environ.items() if k not in ("AGREFINE_TRUSTED_MODULES", "AGREFINE_BUDGET")}
    full.update(env or {})
    proc = subprocess.run([sys.executable, "-m", "agrefine.cli", *args], cwd=cwd, env=full,
                          capture_output=True, text=True, timeout=120)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.returncode, proc.stdout, proc.stderr


FAILED_JSON = ("cannot write output file file/solve.json: Not a directory; no file was changed")
COPIED = "S1: out/S1.json holds the controller of 'S2': NOT certified"
UNSOLVABLE = ("agrefine: no composed controller to simulate: subsystem S2 not solved: no guaranteed composed "
              "controller")


def test_a_failed_json_write_writes_no_controller_file(tmp_path):
    (tmp_path / "file").write_text("a file, not a directory")
    code, _, err = agrefine("solve", str(ROOT / "config/building8.yaml"), "--quiet", "--controllers", "out",
                            "--json", "file/solve.json", cwd=tmp_path)
    assert (code, err.splitlines()[-1]) == (2, f"agrefine: error: {FAILED_JSON}")
    assert not (tmp_path / "out").exists()
    assert f"| `--json` into a path through a regular file | `{FAILED_JSON}` |" in README


def test_a_write_failing_half_way_leaves_every_file_as_it_was(tmp_path, monkeypatch):
    from agrefine.errors import OutputError
    from agrefine.io import output_files as files

    (tmp_path / "S1.json").write_text("old")
    calls = []
    real = files.os.fsync

    def full_disk(fd):
        calls.append(fd)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        real(fd)

    monkeypatch.setattr(files.os, "fsync", full_disk)
    texts = {tmp_path / f"S{i}.json": f"new {i}" for i in range(1, 5)}
    with pytest.raises(OutputError, match=r"S3.json: No space left on device; no file was changed"):
        files.write_files(texts)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S1.json"]  # no temporary file left
    assert (tmp_path / "S1.json").read_text() == "old"
    monkeypatch.setattr(files.os, "fsync", real)
    assert files.write_files(texts) == list(texts)
    assert (tmp_path / "S1.json").read_text() == "new 1"


def test_certify_refuses_a_copy_of_another_subsystems_file(tmp_path):
    config = str(ROOT / "config/building8.yaml")
    assert agrefine("solve", config, "--quiet", "--controllers", "out", cwd=tmp_path)[0] == 0
    assert agrefine("certify", config, "--controllers", "out", cwd=tmp_path)[0] == 0
    (tmp_path / "out/S1.json").write_bytes((tmp_path / "out/S2.json").read_bytes())
    code, out, _ = agrefine("certify", config, "--controllers", "out", cwd=tmp_path)
    assert code == 1 and out.splitlines()[0] == COPIED
    assert out.splitlines()[-1] == "1 controller file(s) not certified"
    code, _, err = agrefine("simulate", config, "--runs", "2", "--controllers", "out", cwd=tmp_path)
    assert (code, err.strip()) == (2, "agrefine: error: out/S1.json: holds the controller of 'S2', not of 'S1'")
    assert f"| `certify` where `S1.json` is a copy of `S2.json` | `{COPIED}` |" in README


def test_simulate_of_an_unsolvable_problem_exits_1(tmp_path):
    code, _, err = agrefine("simulate", str(ROOT / "config/building8_paper.yaml"), "--runs", "2", cwd=tmp_path)
    assert (code, err.splitlines()[-1]) == (1, UNSOLVABLE)
    assert f"| `simulate` of an unsolvable problem (exit 1) | `{UNSOLVABLE}` |" in README


def test_an_untrusted_module_is_never_imported_and_trust_is_explicit(tmp_path):
    (tmp_path / "mymodel.py").write_text(
        "from pathlib import Path\nPath('imported').write_text('code ran')\n"
        "from agrefine_sim.building import building\n\ndef make(**kw):\n    return building(**kw)\n")
    (tmp_path / "p.yaml").write_bytes(edit(b"model: agrefine_sim.building:building", b"model: mymodel:make"))
    env = {"PYTHONPATH": str(tmp_path)}
    code, _, err = agrefine("solve", "p.yaml", "--quiet", cwd=tmp_path, env=env)
    assert code == 2 and "module 'mymodel' is not trusted" in err
    assert not (tmp_path / "imported").exists()
    for how in (["--trust-module", "mymodel"], []):
        more = {} if how else {"AGREFINE_TRUSTED_MODULES": "other, mymodel"}
        code, out, _ = agrefine("solve", "p.yaml", "--quiet", *how, cwd=tmp_path, env={**env, **more})
        assert code == 0 and "32 boxes" in out
        assert (tmp_path / "imported").read_text() == "code ran"
