"""The claims of the READMEs and of docs/*.md that can be checked here, checked by running them as a user would.

The marked blocks (tests/readme_blocks.py): the CLI synopsis against each command's ``--help``,
printed outputs against the commands that print them, and command blocks run in a fresh working
directory with the checkout's venv on PATH. The ROS blocks run in tests/agrefine_ros/test_readme_ros.py
(the ROS tests' private network namespace). Also: the ``--json`` keys, the packages' licenses,
no reference to files outside the repository.
"""
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("readme_blocks", HERE / "readme_blocks.py")
rb = sys.modules.setdefault("readme_blocks", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(rb)

ROOT = rb.ROOT
AGREFINE = str(Path(sys.executable).parent / "agrefine")


def _ids(blocks):
    return [b.where for b in blocks]


def _help_options(words):
    out = subprocess.run([AGREFINE, *words, "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    usage = out.stdout.split("\n\n")[0]
    return set(re.findall(r"\[(--?[\w-]+)", usage)) | set(re.findall(r"(?<![\[\w])(--[\w-]+)", usage)) - {"-h"}


USAGE = rb.blocks(["usage"])


def test_the_readme_has_its_marked_blocks():
    kinds = [b.kind for b in rb.blocks()]
    assert kinds.count("usage") == 1 and "output" in kinds and "ros" in kinds and "ros output" in kinds


#: Lines whose options are no argparse parser's: ``agrefine node`` passes ``--ros-args`` on to the
#: node (its parameters: ``agrefine node NAME --help``), ``agrefine demo`` its arguments to the launch.
PASS_THROUGH = ("agrefine node ", "agrefine demo ")


@pytest.mark.parametrize("line", [ln for b in USAGE for ln in b.lines
                                  if ln.startswith("agrefine ") and not ln.startswith(PASS_THROUGH)])
def test_cli_synopsis_lists_exactly_each_commands_options(line):
    """Every option ``agrefine SUB --help`` shows is in the README's line, and nothing else
    (``topic list | echo``: both subcommands)."""
    synopsis = line.split("   #")[0]
    words = synopsis.split()[1:]
    sub = words[:2] if words[0] in ("keys", "bag", "generate", "service") else words[:1]
    parts = synopsis.split(" | ")
    helped = set()
    for i, part in enumerate(parts):
        cmd = sub if i == 0 else [sub[0], part.split()[0]]
        if cmd == ["topic"]:
            cmd = ["topic", words[1]]
        helped |= _help_options(cmd)
    shown = set(re.findall(r"(?<![\w-])(--?[a-zA-Z][\w-]*)", synopsis))
    helped -= {"-h", "--help"}
    assert shown == helped, f"{line}\nREADME only: {sorted(shown - helped)}; --help only: {sorted(helped - shown)}"


def test_the_pass_through_lines_name_what_their_commands_take():
    (line,) = [ln for b in USAGE for ln in b.lines if ln.startswith("agrefine demo ")]
    doc = subprocess.run([AGREFINE, "demo", "--help"], capture_output=True, text=True, timeout=60).stdout
    for option in re.findall(r"--[\w-]+", line):
        assert option in doc, option
    (line,) = [ln for b in USAGE for ln in b.lines if ln.startswith("agrefine node ")]
    nodes = subprocess.run([AGREFINE, "node", "--help"], capture_output=True, text=True, timeout=60).stdout
    assert nodes.splitlines()[1] == "nodes: " + ", ".join(sorted(line.split()[2].split("|")))


@pytest.mark.parametrize("block", rb.blocks(["output"]), ids=_ids(rb.blocks(["output"])))
def test_printed_output_is_what_the_command_prints(block, tmp_path):
    out = subprocess.run(["bash", "-c", block.command], cwd=rb.workdir(tmp_path), env=rb.environment(tmp_path),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode in (0, 1), out.stderr[-3000:]
    problem = rb.matches(block.lines, out.stdout.splitlines(), block.vary)
    assert problem is None, f"{block.where}: {block.command}\n{problem}"


@pytest.mark.parametrize("block", rb.blocks(["run"]), ids=_ids(rb.blocks(["run"])))
def test_command_blocks_run_as_written(block, tmp_path):
    out = rb.run_script(block, tmp_path, timeout=300)
    assert out.returncode == 0, f"{block.where}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"


def test_every_command_block_waits_for_its_background_jobs_by_pid():
    """``wait %1`` fails ("no such job") when the job ended before it: a race a user loses too."""
    for block in rb.blocks(["run", "ros"]):
        rb.script(block.lines)  # raises on a job spec
    with pytest.raises(ValueError, match="job spec"):
        rb.script(["sleep 0 &", "wait %1  # exit 0"])
    ok = subprocess.run(["bash", "-c", rb.script(["(exit 3) &", "sleep 0.5", "wait $!  # exit 3"])])
    assert ok.returncode == 0


def test_json_keys_are_the_documented_ones(tmp_path):
    """The README's ``--json`` sentence names every key ``solve --json`` writes, and no other."""
    text = (ROOT / "README.md").read_text()
    sentence = text[text.index("`--json` writes the same data"):]
    sentence = sentence[:sentence.index("; `--controllers`")]
    out = subprocess.run([AGREFINE, "solve", "config/building8.yaml", "--quiet", "--json", str(tmp_path / "s.json")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "s.json").read_text())

    def keys_of(name):
        m = re.search(rf"`{name}: \[?\{{([^}}]*)\}}", sentence)
        assert m, f"{name} is not listed with its keys"
        return {k.strip() for k in m.group(1).split(",")}

    listed = re.sub(r"\{[^}]*\}", "", sentence.split("(keys ", 1)[1])
    top = set(re.findall(r"`(\w+)(?::|`(?! listed))", listed))
    assert top == set(doc), f"README: {sorted(top)}; written: {sorted(doc)}"
    assert keys_of("subsystems") == set(doc["subsystems"][0])
    assert keys_of("guaranteed_region") == set(doc["guaranteed_region"])
    assert keys_of("problem") == set(doc["problem"])


@pytest.mark.parametrize("pkg", ["ros2_pkgs/agrefine", "ros2_pkgs/agrefine_ros", "sim",
                                 "ros2_pkgs/agrefine_interfaces"])
def test_each_package_ships_its_license(pkg):
    text = (ROOT / pkg / "LICENSE").read_text()
    assert "Apache License\n                           Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    assert "<license>Apache-2.0</license>" in (ROOT / pkg / "package.xml").read_text()
    if (ROOT / pkg / "setup.py").exists():  # ament_python; the interfaces (ament_cmake) install it in CMake
        setup = (ROOT / pkg / "setup.py").read_text()
        assert 'license="Apache-2.0"' in setup and '["package.xml", "LICENSE"]' in setup  # share/<pkg>/LICENSE
    else:
        assert "install(FILES LICENSE DESTINATION share/${PROJECT_NAME})" in (ROOT / pkg / "CMakeLists.txt").read_text()


def test_the_readme_names_every_document_of_docs():
    """docs/ is the README's depth: each of its documents is named in the README, and each it names exists."""
    text = (ROOT / "README.md").read_text()
    present = {p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md")}
    named = set(re.findall(r"docs/[\w-]+\.md", text))
    assert present and present == named, f"not named: {sorted(present - named)}; missing: {sorted(named - present)}"


def test_the_readme_stays_a_document_of_at_most_400_lines():
    """The user's document; depth goes to docs/, history to CHANGELOG.md."""
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 400, f"README.md has {len(lines)} lines: move depth into docs/"


def test_no_reference_to_files_outside_the_repository():
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    offenders = []
    for name in tracked:
        path = ROOT / name
        if path.suffix not in (".md", ".py", ".yaml", ".txt", ".cfg", ".toml", ".xml", ".c") or not path.is_file():
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if re.search(r"\.\./shared/|/work/|shared platform notes", line):  # /work/: this machine's checkouts
                offenders.append(f"{name}:{n}: {line.strip()}")
    offenders = [o for o in offenders if not o.startswith("tests/test_readme.py:")]
    assert not offenders, "\n".join(offenders)
