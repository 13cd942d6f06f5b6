"""Where a node's keys come from (agrefine_ros.run_keys): the user's keystore, the one a launcher
made, or — for the nodes of one `ros2 launch` or shell script — one made for the run by its
first node; never a keystore of another run, never none without a one-line error."""
import json
import os
import subprocess
import sys
from pathlib import Path


from agrefine.problem import load_problem
from agrefine.trust.signing import Keystore
from agrefine_ros.run_dir import group_identity, group_run_dir
from agrefine_ros.run_keys import RUN_STAMP, node_keystore

ROOT = Path(__file__).resolve().parents[2]
PROBLEM = ROOT / "config" / "building8.yaml"
PRINCIPALS = sorted(["S1", "S2", "S3", "S4", "S5", "coordinator", "simulator"])

RACE = """
import sys
from agrefine.problem import load_problem
from agrefine_ros.run_keys import group_keystore
print(group_keystore(load_problem(sys.argv[1])))
"""


def test_the_nodes_of_one_process_group_race_to_one_keystore(tmp_path):
    """Eight processes of this process group (as the nodes of one `ros2 launch` are) ask at once:
    one keystore, made for this group, complete, 0600 keys in a 0700 directory, nothing left aside."""
    env = {**os.environ, "ROS_HOME": str(tmp_path)}
    procs = [subprocess.Popen([sys.executable, "-c", RACE, str(PROBLEM)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(8)]
    outs = [p.communicate(timeout=60) for p in procs]
    assert [p.returncode for p in procs] == [0] * 8, [o[1] for o in outs]
    paths = {o[0].strip() for o in outs}
    assert len(paths) == 1
    ks = Path(paths.pop())
    group = Path(str(tmp_path / "agrefine")) / group_run_dir().name
    assert ks == group / "keystore"
    assert Keystore(ks).principals == PRINCIPALS
    assert (ks / RUN_STAMP).read_text() == group_identity()
    assert oct((ks / "private").stat().st_mode & 0o777) == "0o700"
    assert {oct(p.stat().st_mode & 0o777) for p in (ks / "private").iterdir()} == {"0o600"}
    assert sorted(p.name for p in group.iterdir()) == ["keystore"]  # no staging directory left


REFUSALS = """
import sys
from pathlib import Path
from agrefine.errors import KeystoreError
from agrefine.problem import load_problem
from agrefine_ros.run_keys import RUN_STAMP, group_keystore

def refusal(problem):
    try:
        group_keystore(problem)
    except KeystoreError as exc:
        return str(exc)
    return None

problem, tmp = load_problem(sys.argv[1]), Path(sys.argv[2])
ks = group_keystore(problem)
assert group_keystore(problem) == ks, "this group's keystore is reused"
(ks / RUN_STAMP).write_text("1234-5678")  # as if left by an earlier run of a recycled pgid
print(refusal(problem))
other = tmp / "elsewhere"
ks.rename(other)
ks.symlink_to(other)                      # a link planted in its place
print(refusal(problem))
"""


def test_a_keystore_of_another_run_or_not_ours_is_refused(tmp_path):
    """In a child of this process (a member of its process group, as a launched node is: pytest
    itself may lead its group when started from an interactive shell)."""
    env = {**os.environ, "ROS_HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", REFUSALS, str(PROBLEM), str(tmp_path)], env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    stale, link = out.stdout.splitlines()
    assert "was made for another run (process group '1234-5678'" in stale
    assert "not a directory of this user's" in link


def test_the_keystore_parameter_and_environment_come_first(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    monkeypatch.delenv("AGREFINE_KEYSTORE", raising=False)
    problem = load_problem(PROBLEM)
    assert node_keystore("/given", problem) == "/given"
    monkeypatch.setenv("AGREFINE_KEYSTORE", "/env")
    assert node_keystore("", problem) == "/env" and node_keystore("/given", problem) == "/given"
    assert not (tmp_path / "agrefine").exists()  # nothing made


def test_a_node_started_on_its_own_without_a_keystore_exits_2(procs, tmp_path):
    """A node that leads its process group (started by hand in a terminal) has no run to share
    keys with: one line naming the parameter, exit 2."""
    node = procs.spawn(["setsid", "-w", sys.executable, "-m", "agrefine_ros.cli", "coordinator", "--ros-args",
                        "-p", f"problem:={PROBLEM}", "-p", f"run_dir:={tmp_path}"])
    assert node.wait(60) == 2
    assert node.stderr.strip().splitlines()[-1] == (
        "coordinator: error: no keystore: set -p keystore:=DIR or $AGREFINE_KEYSTORE (make one with "
        "`agrefine keys init DIR --problem FILE`); a node started on its own has no launch to share keys with")


SCRIPT = """
set -e
for s in S1 S2 S3 S4 S5; do
  "$PY" -m agrefine_ros.cli subsystem --ros-args -r __node:=$s -p problem:="$PROBLEM" &
done
"$PY" -m agrefine_ros.cli simulator --ros-args -p problem:="$PROBLEM" -p scenario:=corners &
status=0
"$PY" -m agrefine_ros.cli coordinator --ros-args -p problem:="$PROBLEM" || status=$?
kill $(jobs -p) 2>/dev/null; wait
exit $status
"""


def test_the_nodes_of_one_script_share_a_keystore_made_for_the_run(procs, tmp_path):
    """What `ros2 launch agrefine_ros building8.launch.yaml` does (its nodes are members of its
    process group, keystore and run_dir empty): the nodes started by one script, given no keystore
    and no run directory, sign and verify with the keys the first of them made, and the loop closes."""
    env = {**os.environ, "ROS_HOME": str(tmp_path), "PY": sys.executable, "PROBLEM": str(PROBLEM)}
    script = procs.spawn(["setsid", "-w", "bash", "-c", SCRIPT], env=env)
    assert script.wait(180) == 0, script.stderr[-4000:]
    (run_dir,) = (tmp_path / "agrefine").iterdir()       # the process group's run directory
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["final"]["final"] == "satisfied"
    assert Keystore(run_dir / "keystore").principals == PRINCIPALS
    assert (run_dir / "keystore" / RUN_STAMP).read_text().startswith(run_dir.name.rsplit("-", 1)[1] + "-")
