"""Tests for agrefine_ros.launcher: parsing/validation, commands, supervision."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from agrefine_ros.launcher import (
    LaunchFileError,
    launch_main,
    load_launch_file,
    node_command,
    parse_launch,
    plan_for_run,
)
from agrefine_ros.params import RATE_PARAM, STEPS_PARAM
from agrefine_ros.run_dir import make_run_dir

DATA = Path(__file__).resolve().parent / "data"
TL = DATA / "talker_listener.launch.yaml"
#: Both ways the launcher starts a node: forked by its fork server (the default), or Popen.
PATHS = pytest.mark.parametrize("fork", [True, False], ids=["fork-server", "popen"])


def _env(fork):
    return dict(os.environ, AGREFINE_FORK_SERVER="1" if fork else "0")


def _plan(text, **args):
    return parse_launch(yaml.safe_load(textwrap.dedent(text)), args)


NODE = "    pkg: agrefine_testnodes\n    exec: talker\n"


def test_parse_substitutes_args_and_defaults():
    plan = load_launch_file(TL, {"expect": "5"})
    assert plan.args == {"expect": "5", "code": "0"}
    talker, listener = plan.nodes
    assert (talker.name, talker.exec, talker.on_exit_shutdown) == ("talker", "talker", False)
    assert listener.on_exit_shutdown is True
    assert dict(listener.params)["expect"] == "5"
    assert dict(talker.params)["period"] == 0.05


@pytest.mark.parametrize("text, key", [
    ("launch:\n- node:\n    exec: talker\n", "launch[0].node.pkg"),
    ("launch:\n- node:\n    pkg: p\n", "launch[0].node.exec"),
    ("launch:\n- node:\n" + NODE + "    respawn: true\n", "launch[0].node.respawn"),
    ("launch:\n- node:\n" + NODE + "    on_exit: restart\n", "launch[0].node.on_exit"),
    ("launch:\n- node:\n" + NODE + "    output: loud\n", "launch[0].node.output"),
    ("launch:\n- node:\n" + NODE + "    param:\n    - {name: a}\n", "launch[0].node.param[0].value"),
    ("launch:\n- node:\n" + NODE + "    param: {a: 1}\n", "launch[0].node.param"),
    ("launch:\n- node:\n" + NODE + "    name: $(var nope)\n", "launch[0].node.name"),
    ("launch:\n- node:\n" + NODE + "    args: $(find-pkg-share x)\n", "launch[0].node.args"),
    ("launch:\n- arg: {default: x}\n- node:\n" + NODE, "launch[0].arg.name"),
    ("launch:\n- include: {file: x}\n", "launch[0].include"),
    ("launch:\n- node:\n" + NODE + "- node:\n" + NODE, "launch[1].node.name"),
    ("nodes: []\n", "missing top-level key 'launch'"),
    ("launch:\n- {}\n", "launch[0]: each entry must have exactly one key"),
])
def test_malformed_launch_files_name_the_key(text, key):
    with pytest.raises(LaunchFileError) as err:
        _plan(text)
    assert key in str(err.value)


@pytest.mark.parametrize("value, reason", [
    ("$(var seed", "unclosed substitution '$(var seed' (no ')')"),
    ("x-$(var seed", "unclosed substitution '$(var seed' (no ')')"),
    ("$(var $(var seed))", "nested substitution in '$(var $(var seed)'"
     " (a substitution cannot contain '(' or another '$(')"),
    ("$(env $(var seed) 1)", "nested substitution in '$(env $(var seed)'"
     " (a substitution cannot contain '(' or another '$(')"),
    ("$(var (seed))", "nested substitution in '$(var (seed)'"
     " (a substitution cannot contain '(' or another '$(')"),
])
def test_unclosed_or_nested_substitutions_are_errors(value, reason):
    text = ("launch:\n- arg: {name: seed, default: '3'}\n- node:\n" + NODE
            + f"    param:\n    - {{name: seed, value: '{value}'}}\n")
    with pytest.raises(LaunchFileError) as err:
        _plan(text)
    assert str(err.value) == f"launch[1].node.param[0].value: {reason}"


def test_closed_substitutions_still_work_next_to_parentheses():
    plan = _plan("launch:\n- arg: {name: seed, default: '3'}\n- node:\n" + NODE
                 + "    param:\n    - {name: s, value: '(a) $(var seed)-$(var seed) b)'}\n")
    assert dict(plan.nodes[0].params)["s"] == "(a) 3-3 b)"


def test_cli_refuses_an_unclosed_substitution_before_starting_nodes(tmp_path, capsys):
    """The `$(var seed` of issue 8: exit 2, one line naming file, key and reason, no run."""
    bad = tmp_path / "bad.launch.yaml"
    bad.write_text("launch:\n- arg: {name: seed, default: '0'}\n- node:\n" + NODE
                   + "    param:\n    - {name: seed, value: $(var seed}\n")
    run_dir = tmp_path / "run"
    assert launch_main([str(bad), "--run-dir", str(run_dir)]) == 2
    captured = capsys.readouterr()
    assert captured.err == (f"agrefine: error: {bad}: launch[1].node.param[0].value: "
                            "unclosed substitution '$(var seed' (no ')')\n")
    assert "started" not in captured.out and not run_dir.exists()


def test_undeclared_and_missing_launch_args():
    with pytest.raises(LaunchFileError, match="typo"):
        load_launch_file(TL, {"typo": "1"})
    with pytest.raises(LaunchFileError, match="has no default; pass need:=VALUE"):
        _plan("launch:\n- arg: {name: need}\n- node:\n" + NODE)


def test_node_command_uses_entry_point_and_node_specific_params():
    plan = _plan("""\
        launch:
        - arg: {name: problem, default: config/building8.yaml}
        - node:
            pkg: agrefine_testnodes
            exec: talker
            name: S1
            args: --flag "two words"
            remap: [{from: chatter, to: /x}]
            param:
            - {name: problem, value: $(var problem)}
            - {name: weird, value: "a: b"}
            - {name: flag, value: true}
        - node:
            pkg: agrefine_testnodes
            exec: listener
            name: L
            namespace: agrefine
            param: [{name: k, value: 3}]
        """)
    cmd = node_command(plan.nodes[0])
    assert cmd[:3] == [sys.executable, "-c",
                       "import sys; from agrefine_ros_testnodes import talker; sys.exit(talker())"]
    assert cmd[3:] == ["--flag", "two words", "--ros-args", "-r", "__node:=S1",
                       "-r", "chatter:=/x", "-p", "S1:problem:=config/building8.yaml",
                       "-p", "S1:weird:='a: b'", "-p", "S1:flag:=true"]
    ns_cmd = node_command(plan.nodes[1])
    assert ns_cmd[-6:] == ["-r", "__node:=L", "-r", "__ns:=/agrefine", "-p", "k:=3"]


def test_unknown_package_or_executable():
    plan = _plan("launch:\n- node: {pkg: agrefine_testnodes, exec: nope}\n")
    with pytest.raises(LaunchFileError, match=r"launch\[0\]\.node\.exec: .*available: .*talker"):
        node_command(plan.nodes[0])
    plan = _plan("launch:\n- node: {pkg: no_such_dist_xyz, exec: a}\n")
    with pytest.raises(LaunchFileError, match=r"launch\[0\]\.node\.pkg"):
        node_command(plan.nodes[0])


def test_an_alias_bomb_is_refused_by_the_bounded_loader(tmp_path, capsys):
    """Issue 18 §6: 684 bytes whose arg name expands to 9^7 strings (str() of it: 189 MB and a 40 MB error
    line before; one more level, 1.7 GB) is refused while parsed, in one line, exit 2."""
    bomb = ["launch:", "- arg: {name: a, default: x, description: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]}"]
    bomb += ["- arg: {name: a%d, default: x, description: &a%d [%s]}" % (i, i, ", ".join(["*a%d" % (i - 1)] * 9))
             for i in range(1, 7)]
    bad = tmp_path / "bomb.launch.yaml"
    bad.write_text("\n".join(bomb + ["- arg: {name: *a6}"]) + "\n")
    with pytest.raises(LaunchFileError) as err:
        load_launch_file(bad)
    assert str(err.value) == f"{bad}: refused at line 7, column 49: more than 100000 nodes (aliases expanded)"
    assert launch_main([str(bad), "--run-dir", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err == f"agrefine: error: {err.value}\n"
    assert not (tmp_path / "run").exists()


def test_cli_errors_return_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "home"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("launch:\n- node: {exec: x}\n")
    assert launch_main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("agrefine: error: ") and "launch[0].node.pkg" in err
    assert launch_main([str(tmp_path / "missing.yaml")]) == 2
    assert launch_main([str(TL), "notanarg"]) == 2
    assert "expected NAME:=VALUE" in capsys.readouterr().err
    assert not (tmp_path / "home").exists()  # no run directory made


def test_dry_run_prints_commands(capsys):
    assert launch_main([str(TL), "code:=7", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "[listener] " in out and "-p listener:exit_code:=7" in out
    assert "on_exit: shutdown" in out


def test_options_and_launch_arguments_in_any_order(capsys, tmp_path):
    """``agrefine launch FILE --run-dir D code:=3`` and every other order (issue 9 §4)."""
    orders = [[str(TL), "--run-dir", str(tmp_path), "code:=3", "--dry-run"],
              ["--run-dir", str(tmp_path), str(TL), "--dry-run", "code:=3"],
              [str(TL), "code:=3", "--dry-run", "--run-dir", str(tmp_path)]]
    outs = []
    for argv in orders:
        assert launch_main(argv) == 0
        outs.append(capsys.readouterr().out)
    assert outs[0] == outs[1] == outs[2]
    assert outs[0].splitlines()[0] == f"# AGREFINE_RUN_DIR={tmp_path}"
    assert "-p listener:exit_code:=3" in outs[0]


def test_find_pkg_share_substitution(tmp_path, monkeypatch, capsys):
    prefix = tmp_path / "prefix"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "demo_pkg").write_text("")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    plan = _plan("""\
        launch:
        - arg: {name: problem, default: $(find-pkg-share demo_pkg)/config/b.yaml}
        - node: {pkg: agrefine_testnodes, exec: talker, param: [{name: p, value: $(var problem)}]}
        """)
    assert plan.args["problem"] == f"{prefix}/share/demo_pkg/config/b.yaml"
    # `agrefine launch PKG FILE`, as `ros2 launch`: $(find-pkg-share PKG)/launch/FILE.
    (prefix / "share" / "demo_pkg" / "launch").mkdir(parents=True)
    shutil.copy(TL, prefix / "share" / "demo_pkg" / "launch" / "tl.launch.yaml")
    assert launch_main(["demo_pkg", "tl.launch.yaml", "code:=4", "--dry-run"]) == 0
    assert "-p listener:exit_code:=4" in capsys.readouterr().out
    assert launch_main(["no_such_pkg", "tl.launch.yaml", "--dry-run"]) == 2
    assert "package 'no_such_pkg' not found" in capsys.readouterr().err
    with pytest.raises(LaunchFileError, match=r"launch\[0\]\.arg\.default: package 'no_such_pkg' not found"):
        _plan("launch:\n- arg: {name: a, default: $(find-pkg-share no_such_pkg)}\n- node:\n" + NODE)


def test_make_run_dir_is_the_nodes_default_made_new(tmp_path, monkeypatch):
    """One default: a launcher's run directory is the nodes' (the process group's), made new."""
    from agrefine_ros.run_dir import default_run_dir, group_run_dir
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "home"))
    monkeypatch.delenv("AGREFINE_RUN_DIR", raising=False)
    group = group_run_dir()
    assert group.parent == tmp_path / "home" / "agrefine" and group.name.endswith(f"-{os.getpgid(0)}")
    assert default_run_dir() == group
    a, b = make_run_dir(), make_run_dir()  # two launches of one process group (a script)
    assert a == group and b == group.with_name(group.name + "-2")
    assert a.is_dir() and b.is_dir()
    assert make_run_dir(str(tmp_path / "given")) == tmp_path / "given"  # given: may exist
    assert make_run_dir(str(tmp_path / "given")) == tmp_path / "given"
    monkeypatch.setenv("AGREFINE_RUN_DIR", str(tmp_path / "env"))
    assert default_run_dir() == tmp_path / "env" and make_run_dir() == tmp_path / "env"


def _started_pids(proc, names, timeout=20):
    pids = {}
    for name in names:
        pids[name] = int(proc.wait_for_line(rf"\[launch\] started {name} \(pid (\d+)\)",
                                            timeout).group(1))
    return pids


@PATHS
def test_on_exit_node_status_propagates_and_others_are_stopped(procs, tmp_path, wait_pid_gone, fork):
    run_dir = tmp_path / "run"
    launch = procs.python("-m", "agrefine_ros.launcher", str(TL), "code:=4", "expect:=3",
                          "--run-dir", str(run_dir), env=_env(fork))
    pids = _started_pids(launch, ["talker", "listener"])
    assert launch.wait(timeout=40) == 4
    out = launch.stdout
    assert re.search(r"^\[listener\] listener got 3: \['msg \d+', 'msg \d+', 'msg \d+'\]$", out, re.M)
    assert "listener has on_exit: shutdown" in out
    assert all(wait_pid_gone(pid, 5) for pid in pids.values())
    assert "listener got 3" in (run_dir / "log" / "listener.log").read_text()
    assert f"[talker] talker ready run_dir={run_dir.resolve()}" in out.splitlines()


def test_crash_of_other_node_does_not_stop_the_run(procs, tmp_path, wait_pid_gone):
    lf = tmp_path / "crash.launch.yaml"
    lf.write_text(textwrap.dedent("""\
        launch:
        - node: {pkg: agrefine_testnodes, exec: talker, name: talker}
        - node:
            pkg: agrefine_testnodes
            exec: crasher
            name: crasher
            param: [{name: code, value: 5}, {name: delay, value: 0.3}]
        """))
    launch = procs.python("-m", "agrefine_ros.launcher", str(lf), "--run-dir", str(tmp_path / "a"))
    pids = _started_pids(launch, ["talker", "crasher"])
    launch.wait_for_line(r"crasher \(pid %d\) exited with status 5" % pids["crasher"], 20)
    launch.wait_for_line(r"crasher failed \(status 5\); the run goes on", 5)
    # The crash is only logged: the launcher and the talker keep running.
    assert launch.popen.poll() is None
    with open(f"/proc/{pids['talker']}/stat") as f:
        assert f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    launch.signal(signal.SIGTERM)
    assert launch.wait(timeout=30) == 143
    assert wait_pid_gone(pids["talker"], 5)
    assert "stopping the others" not in launch.stdout.split("received SIGTERM")[0]

    # Every node exits by itself, none with on_exit: shutdown: 1 if any failed.
    lf.write_text(textwrap.dedent("""\
        launch:
        - node: {pkg: agrefine_testnodes, exec: crasher, name: ok, param: [{name: code, value: 0}]}
        - node: {pkg: agrefine_testnodes, exec: crasher, name: bad, param: [{name: code, value: 3}]}
        """))
    launch = procs.python("-m", "agrefine_ros.launcher", str(lf), "--run-dir", str(tmp_path / "c"))
    assert launch.wait(timeout=40) == 1
    assert "bad failed (status 3)" in launch.stdout


@PATHS
def test_sigterm_returns_143_and_escalates(procs, tmp_path, wait_pid_gone, fork):
    lf = tmp_path / "stubborn.launch.yaml"
    lf.write_text("launch:\n- node: {pkg: agrefine_testnodes, exec: talker, name: talker}\n"
                  "- node: {pkg: agrefine_testnodes, exec: stubborn, name: stubborn}\n")
    launch = procs.python("-m", "agrefine_ros.launcher", str(lf), "--run-dir", str(tmp_path / "b"),
                          "--sigterm-timeout", "1", env=_env(fork))
    pids = _started_pids(launch, ["talker", "stubborn"])
    launch.wait_for_line(r"^\[talker\] talker ready")
    launch.wait_for_line(r"^\[stubborn\] stubborn ready")
    launch.signal(signal.SIGTERM)
    assert launch.wait(timeout=30) == 143
    assert "stubborn (pid %d) did not stop, sending SIGKILL" % pids["stubborn"] in launch.stdout
    assert "talker (pid %d) did not stop" % pids["talker"] not in launch.stdout
    assert all(wait_pid_gone(pid, 5) for pid in pids.values())


def test_sigint_returns_130(procs, tmp_path, wait_pid_gone):
    launch = procs.python("-m", "agrefine_ros.launcher", str(TL), "expect:=1000000",
                          "--run-dir", str(tmp_path / "r"))
    pids = _started_pids(launch, ["talker", "listener"])
    launch.wait_for_line(r"^\[listener\] listener ready")
    launch.signal(signal.SIGINT)
    assert launch.wait(timeout=30) == 130
    assert "did not stop" not in launch.stdout
    assert all(wait_pid_gone(pid, 5) for pid in pids.values())


def test_shipped_building8_launch_file_parses():
    path = Path(__file__).resolve().parents[2] / "ros2_pkgs/agrefine_ros/launch/building8.launch.yaml"
    plan = load_launch_file(path, {"problem": "config/other.yaml"})
    names = [n.name for n in plan.nodes]
    assert names == ["recorder", "S1", "S2", "S3", "S4", "S5", "simulator", "coordinator"]
    assert [n.name for n in plan.nodes if n.on_exit_shutdown] == ["coordinator"]
    graph = {"problem": "config/other.yaml", "run_dir": "", "keystore": "", "rate": "7200.0",
             "scenario": "random", "seed": "0", "plot": "true", "steps": "", "max_bag_size": "67108864",
             "max_bag_duration": "0.0", "max_bag_files": "0", "wait_for_node": "recorder"}
    for node in plan.nodes:  # the graph's arguments, written once, reach every node
        assert dict(node.params) == graph, node.name
        assert node.pkg == "agrefine_ros" and node.namespace == "" and node.remaps == [("/clock", "clock")]
    assert [n.exec for n in plan.nodes] == ["recorder_node"] + ["subsystem_node"] * 5 + ["simulator_node",
                                                                                         "coordinator_node"]
    assert float(graph["rate"]) == RATE_PARAM.default  # the nodes' default: one value
    assert STEPS_PARAM.default is None  # steps: '' and unset mean the same (agrefine_ros.params.last_step)
    from agrefine_ros.recorder_node import PARAMETERS as RECORDER
    defaults = {p.name: p.default for p in RECORDER}
    assert [int(graph["max_bag_size"]), float(graph["max_bag_duration"]), int(graph["max_bag_files"])] == [
        defaults["max_bag_size"], defaults["max_bag_duration"], defaults["max_bag_files"]]
    plan = load_launch_file(path, {"keystore": "/ks", "namespace": "/west", "run_dir": "/r"})
    assert {dict(n.params)["keystore"] for n in plan.nodes} == {"/ks"}
    assert {dict(n.params)["run_dir"] for n in plan.nodes} == {"/r"}
    assert {n.namespace for n in plan.nodes} == {"/west"}
    text = path.read_text()
    for arg in ("run_dir", "keystore", "problem", "rate", "namespace", "steps", "max_bag_size"):
        assert text.count(f"$(var {arg})") == 1, arg  # one row each
    plan = load_launch_file(path, {"scenario": "corners", "seed": "3"})
    assert dict(plan.nodes[6].params)["scenario"] == "corners"
    robots = load_launch_file(path.with_name("robots3.launch.yaml"))
    assert [n.name for n in robots.nodes] == ["recorder", "R1", "R2", "R3", "simulator", "coordinator"]
    assert {dict(n.params)["rate"] for n in robots.nodes} == {"2.0"}
    assert "-p simulator:seed:=3" in " ".join(node_command(plan.nodes[6]))
    # agrefine demo has its fork server import these before the launcher reads the file.
    from agrefine_ros.demo import NODE_MODULES
    from agrefine_ros.launcher import resolve_executable
    assert sorted({resolve_executable(n.pkg, n.exec)[0] for n in plan.nodes}) == sorted(NODE_MODULES)


def test_a_node_dying_of_a_bad_argument_ends_the_launch_with_a_clear_error(procs, tmp_path):
    """The simulator refuses ``seed`` = ``$(var seed`` (exit 2): the launch ends at once with 2."""
    shipped = Path(__file__).resolve().parents[2] / "config" / "building8.launch.yaml"
    problem = Path(__file__).resolve().parents[2] / "config" / "building8.yaml"
    launch = procs.python("-m", "agrefine_ros.launcher", str(shipped), f"problem:={problem}",
                          "seed:=$(var seed", "--run-dir", str(tmp_path / "run"))
    assert launch.wait(timeout=60) == 2, launch.stdout[-3000:]
    out = launch.stdout
    assert re.search(r"\[launch\] error: simulator exited with status 2 \(a bad argument, parameter or file\): "
                     r"simulator: error: parameter 'seed': expected int \(default 0\), got '\$\(var seed' "
                     r"\(string\); stopping the run", out), out[-3000:]
    assert "[launch] died during the run: simulator (status 2)" in out
    assert "Traceback" not in launch.stderr


# The fork server (agrefine_ros.forkserver) and the plain Popen path --------------------------
def _children(pid):
    """PIDs whose parent is ``pid`` (from /proc), zombies excepted."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] not in ("Z", "X"):
                out.append(int(entry))
    return out


def test_both_start_paths_give_a_node_the_same_process(procs, tmp_path):
    lf = tmp_path / "probe.launch.yaml"
    lf.write_text("launch:\n- node: {pkg: agrefine_testnodes, exec: probe, name: probe, output: screen}\n")
    seen = {}
    for fork in (True, False):
        launch = procs.python("-m", "agrefine_ros.launcher", str(lf), "--run-dir", str(tmp_path / f"run{fork}"),
                              env=_env(fork), cwd=str(tmp_path))
        assert launch.wait(60) == 0, launch.stdout
        (line,) = [l for l in launch.stdout.splitlines() if l.startswith("[probe] {")]
        seen[fork] = json.loads(line[len("[probe] "):])
        seen[fork]["launcher"] = launch.pid
        assert "probe (pid" in launch.stdout and "exited with status 0" in launch.stdout
    forked, plain = seen[True], seen[False]
    assert plain.pop("ppid") == plain.pop("launcher")
    assert forked.pop("ppid") != forked.pop("launcher")  # its parent is the fork server
    for d, fork in ((forked, True), (plain, False)):
        assert d["env"].pop("AGREFINE_RUN_DIR") == str((tmp_path / f"run{fork}").resolve())
        assert d["env"].pop("AGREFINE_FORK_SERVER") == ("1" if fork else "0")
    # The fork server runs numpy's OpenBLAS with one thread (no thread in it when it forks).
    assert forked["env"].pop("OPENBLAS_NUM_THREADS") == plain["env"].pop("OPENBLAS_NUM_THREADS", "1")
    assert forked == plain
    assert plain["session_leader"] and plain["pdeathsig"] == signal.SIGTERM and plain["stdin"] == "/dev/null"
    assert plain["cwd"] == str(tmp_path) and plain["argv"][:1] == ["-c"] and "__node:=probe" in plain["argv"]
    assert plain["python_threads"] == 1 and plain["blocked"] == [] and plain["stdout_write_through"]


@PATHS
def test_a_killed_node_is_reported_and_the_run_goes_on(procs, tmp_path, wait_pid_gone, fork):
    run_dir = tmp_path / "run"
    launch = procs.python("-m", "agrefine_ros.launcher", str(TL), "expect:=1000000",
                          "--run-dir", str(run_dir), env=_env(fork))
    pids = _started_pids(launch, ["talker", "listener"])
    launch.wait_for_line(r"^\[talker\] talker ready")
    launch.wait_for_line(r"^\[listener\] listener ready")
    os.kill(pids["talker"], signal.SIGKILL)
    launch.wait_for_line(r"talker \(pid %d\) exited with status 137" % pids["talker"], 20)
    launch.wait_for_line(r"talker failed \(status 137\); the run goes on", 5)
    assert launch.popen.poll() is None and not wait_pid_gone(pids["listener"], 0.5)
    launch.signal(signal.SIGTERM)
    assert launch.wait(30) == 143
    assert wait_pid_gone(pids["listener"], 5)
    assert "[launch] died during the run: talker (status 137)" in launch.stdout
    assert "talker ready" in (run_dir / "log" / "talker.log").read_text()
    assert "listener ready" in (run_dir / "log" / "listener.log").read_text()


@PATHS
def test_kill_9_of_the_launcher_leaves_no_process_behind(procs, tmp_path, wait_pid_gone, fork):
    launch = procs.python("-m", "agrefine_ros.launcher", str(TL), "expect:=1000000",
                          "--run-dir", str(tmp_path / "run"), env=_env(fork))
    pids = _started_pids(launch, ["talker", "listener"])
    launch.wait_for_line(r"^\[talker\] talker ready")
    launch.wait_for_line(r"^\[listener\] listener ready")
    children = _children(launch.pid)
    if fork:  # the nodes are the fork server's children, it is the launcher's only one
        (server,) = children
        assert sorted(_children(server)) == sorted(pids.values())
    else:
        assert sorted(children) == sorted(pids.values())
    launch.signal(signal.SIGKILL)
    assert launch.wait(10) == -signal.SIGKILL
    assert all(wait_pid_gone(pid, 10) for pid in [*pids.values(), *children])


def test_the_fork_server_starts_no_thread_of_its_own(procs, tmp_path):
    """It has the threads any process that imported rclpy has (LTTng-UST's listeners, which it
    forks around with LTTng's own fork hooks), and OpenBLAS starts none in it."""
    from agrefine_ros.rosenv import ros_environment

    launch = procs.python("-m", "agrefine_ros.launcher", str(TL), "expect:=1000000",
                          "--run-dir", str(tmp_path / "run"), env=_env(True))
    _started_pids(launch, ["talker", "listener"])
    launch.wait_for_line(r"^\[listener\] listener ready")
    (server,) = _children(launch.pid)
    env = dict(ros_environment(), OPENBLAS_NUM_THREADS="1")
    ref = subprocess.run([sys.executable, "-c", "import os, numpy, rclpy; print(len(os.listdir('/proc/self/task')))"],
                         env=env, capture_output=True, text=True, check=True)
    assert len(os.listdir(f"/proc/{server}/task")) == int(ref.stdout)
    assert b"OPENBLAS_NUM_THREADS=1" in Path(f"/proc/{server}/environ").read_bytes().split(b"\0")
    launch.signal(signal.SIGTERM)
    assert launch.wait(30) == 143


def test_a_killed_fork_server_takes_its_nodes_with_it(procs, tmp_path, wait_pid_gone):
    """Its nodes get SIGTERM (PR_SET_PDEATHSIG); the launcher counts them as ended by it."""
    launch = procs.python("-m", "agrefine_ros.launcher", str(TL), "expect:=1000000",
                          "--run-dir", str(tmp_path / "run"), env=_env(True))
    pids = _started_pids(launch, ["talker", "listener"])
    launch.wait_for_line(r"^\[listener\] listener ready")
    (server,) = _children(launch.pid)
    os.kill(server, signal.SIGKILL)
    assert launch.wait(30) == 143  # the listener (on_exit: shutdown) ended by SIGTERM
    assert all(wait_pid_gone(pid, 10) for pid in pids.values())
    assert "listener (pid %d) exited with status 143" % pids["listener"] in launch.stdout
    assert f"the fork server (pid {server}) exited with status 137" in launch.stdout


def test_the_fork_server_switch_is_one_flag(monkeypatch, capsys, tmp_path):
    """``--no-fork-server``, else ``$AGREFINE_FORK_SERVER`` read by agrefine.env's one parser."""
    from agrefine_ros.forkserver import wanted
    assert wanted(False, {}) and not wanted(True, {})
    assert not wanted(False, {"AGREFINE_FORK_SERVER": "false"}) and wanted(False, {"AGREFINE_FORK_SERVER": "on"})
    monkeypatch.setenv("AGREFINE_FORK_SERVER", "sometimes")
    assert launch_main([str(TL), "--run-dir", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.startswith(
        "agrefine: error: environment variable AGREFINE_FORK_SERVER='sometimes': expected one of")
    assert not (tmp_path / "r").exists()


def test_plan_for_run_fills_run_dir_and_a_fresh_keystore(tmp_path):
    from agrefine.trust.signing import Keystore
    path = Path(__file__).resolve().parents[2] / "config" / "building8.launch.yaml"
    plan = plan_for_run(str(path), [], tmp_path)
    ks = tmp_path / "keystore"
    assert {dict(n.params)["run_dir"] for n in plan.nodes} == {str(tmp_path)}
    assert {dict(n.params)["keystore"] for n in plan.nodes} == {str(ks)}
    assert Keystore(ks).principals == sorted(["S1", "S2", "S3", "S4", "S5", "coordinator", "simulator"])
    assert oct((ks / "private").stat().st_mode & 0o777) == "0o700"
    assert {oct(p.stat().st_mode & 0o777) for p in (ks / "private").iterdir()} == {"0o600"}
    given = plan_for_run(str(path), ["keystore:=/mine"], tmp_path / "b")
    assert {dict(n.params)["keystore"] for n in given.nodes} == {"/mine"}
    assert not (tmp_path / "b").exists()


def test_no_fork_server_option_and_environment(procs, tmp_path):
    for args, env in ((["--no-fork-server"], None), ([], dict(os.environ, AGREFINE_FORK_SERVER="0"))):
        launch = procs.python("-m", "agrefine_ros.launcher", str(TL), "expect:=1000000", *args,
                              "--run-dir", str(tmp_path / "run"), env=env)
        pids = _started_pids(launch, ["talker", "listener"])
        launch.wait_for_line(r"^\[listener\] listener ready")
        assert sorted(_children(launch.pid)) == sorted(pids.values())
        launch.signal(signal.SIGTERM)
        assert launch.wait(30) == 143


def test_the_fork_server_refuses_malformed_requests_and_keeps_serving(tmp_path):
    """Not JSON, a request of the wrong shape, a fork request without its three descriptors:
    refused (an error reply where the request has an id), no fork, nothing it was sent kept
    open, and the next request forks."""
    from agrefine_ros import forkserver
    from agrefine_ros.rosenv import ros_environment

    env = ros_environment()
    server = forkserver.ForkServer(sys.executable, env, [])

    def run(status):
        out_r, out_w = os.pipe()
        null = os.open(os.devnull, os.O_RDONLY)
        child = server.spawn([sys.executable, "-c", f"import sys; print('forked'); sys.exit({status})"], env,
                             str(tmp_path), (null, out_w, out_w), os.fdopen(out_r, "rb"), None)
        for fd in (null, out_w):
            os.close(fd)
        assert child.wait(30) == status
        assert child.stdout.read() == b"forked\n"
        child.stdout.close()

    def open_files():
        fds = f"/proc/{server.proc.pid}/fd"
        return sorted(os.readlink(f"{fds}/{f}") for f in os.listdir(fds))

    try:
        run(0)  # the server is in its loop
        before = open_files()
        server.sock.send(b"{not json")
        forkserver._send(server.sock, ["a list"])
        forkserver._send(server.sock, {"preload": "numpy"})
        with open(os.devnull) as null:  # a fork request with one descriptor, not three
            forkserver._send(server.sock, {"id": 10**6, "argv": ["-c"], "env": {}, "cwd": "/", "code": "pass"},
                             [null.fileno()])
        run(3)
        assert server.proc.poll() is None and not server.lost
        assert open_files() == before
    finally:
        assert server.close() == 0


@pytest.mark.parametrize("fork", [False, True])
def test_a_node_that_cannot_be_started_ends_the_run_with_an_error(tmp_path, fork):
    """An interpreter that does not exist: Popen cannot run it, the fork server is not started
    with it; one ``[launch] error:`` line, status 1, no traceback."""
    import io

    from agrefine_ros.launcher.supervisor import Launcher

    out = io.StringIO()
    launcher = Launcher(load_launch_file(TL, {"expect": "5"}), tmp_path / "run", stdout=out, stderr=out,
                        python=str(tmp_path / "no-such-python"), fork_server=fork)
    assert launcher.run() == 1
    lines = out.getvalue().splitlines()
    assert any(line.startswith("[launch] error: a node could not be started: ") and "no-such-python" in line
               for line in lines), lines
