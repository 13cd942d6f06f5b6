"""docker/compose.yaml and docker/Dockerfile as a reviewer reads them (no Docker needed)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _ros_arg(command, flag, prefix):
    return [command[i + 1] for i, a in enumerate(command[:-1]) if a == flag and command[i + 1].startswith(prefix)]


def test_compose_services_have_own_node_names_and_the_launch_files_order():
    services = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())["services"]
    names = {svc: _ros_arg(spec["command"], "-r", "__node:=") for svc, spec in services.items()}
    assert all(len(v) == 1 for v in names.values()), names
    assert {svc: v[0].split(":=")[1] for svc, v in names.items()} == {svc: svc for svc in services}
    coordinator = services["coordinator"]
    assert "wait_for_node:=recorder" in _ros_arg(coordinator["command"], "-p", "wait_for_node")
    assert coordinator["depends_on"] == ["recorder"]


def test_image_runs_as_non_root_without_test_dependencies():
    lines = (ROOT / "docker" / "Dockerfile").read_text().splitlines()
    users = [line.split()[1] for line in lines if line.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    installs = " ".join(line for line in lines if "pip install" in line)
    assert "requirements.txt" in installs and "requirements-test.txt" not in installs
    runtime = (ROOT / "requirements.txt").read_text()
    for test_only in ("pytest", "hypothesis", "colcon"):
        assert test_only not in runtime


KEYSTORE_IN_CONTAINER = "/app/keystore"
SIGNERS = {"S1": "S1", "S2": "S2", "S3": "S3", "S4": "S4", "S5": "S5", "coordinator": "coordinator",
           "simulator": "simulator"}


def _compose():
    return yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())


def _keystore_mounts(spec):
    """``{container path: host path}`` of a service's keystore volumes (``${KEYSTORE:-./keystore}``)."""
    mounts = {}
    for volume in spec.get("volumes", []):
        host, container, mode = volume.rsplit(":", 2) if volume.endswith(":ro") else (*volume.rsplit(":", 1), "")
        if container.startswith(KEYSTORE_IN_CONTAINER):
            assert mode == "ro", volume
            mounts[container] = host
    return mounts


def test_each_signing_service_mounts_only_its_own_private_key_and_the_public_keys():
    services = _compose()["services"]
    assert set(services) == set(SIGNERS) | {"recorder"}
    for svc, principal in SIGNERS.items():
        spec = services[svc]
        assert spec["environment"]["AGREFINE_KEYSTORE"] == KEYSTORE_IN_CONTAINER, svc
        assert _keystore_mounts(spec) == {
            f"{KEYSTORE_IN_CONTAINER}/manifest.json": "${KEYSTORE:-./keystore}/manifest.json",
            f"{KEYSTORE_IN_CONTAINER}/public": "${KEYSTORE:-./keystore}/public",
            f"{KEYSTORE_IN_CONTAINER}/private/{principal}.key": f"${{KEYSTORE:-./keystore}}/private/{principal}.key",
        }, svc
    assert _keystore_mounts(services["recorder"]) == {}
    assert "AGREFINE_KEYSTORE" not in services["recorder"]["environment"]
    for spec in services.values():  # the run directory every container mounts holds no keys
        assert [v for v in spec["volumes"] if v.startswith("../runs")] == ["../runs:/app/runs"]
    assert "docker/keystore" in (ROOT / "docker" / "Dockerfile.dockerignore").read_text().split()


def test_the_documented_keys_init_makes_what_every_service_mounts(tmp_path):
    """Run the compose file's own `agrefine keys init` line, then give each service exactly its
    mounts: it can load its private key and no other principal's."""
    from agrefine.errors import KeystoreError
    from agrefine.trust.signing import Keystore, Signer

    text = (ROOT / "docker" / "compose.yaml").read_text()
    (line,) = [ln for ln in text.splitlines() if "agrefine keys init" in ln]
    command = line.split("&&")[-1].split()  # '.venv/bin/agrefine keys init docker/keystore --problem ...'
    assert command[:4] == [".venv/bin/agrefine", "keys", "init", "docker/keystore"]
    (tmp_path / "docker").mkdir()
    (tmp_path / "config").symlink_to(ROOT / "config")
    out = subprocess.run([str(Path(sys.executable).parent / "agrefine"), *command[1:]], cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    docker_dir = tmp_path / "docker"
    for svc, principal in SIGNERS.items():
        view = tmp_path / f"view-{svc}"
        for container, host in _keystore_mounts(_compose()["services"][svc]).items():
            source = docker_dir / host.replace("${KEYSTORE:-./keystore}", "keystore")
            target = view / Path(container).relative_to(KEYSTORE_IN_CONTAINER)
            target.parent.mkdir(parents=True, exist_ok=True)
            (shutil.copytree if source.is_dir() else shutil.copy2)(source, target)
        keystore = Keystore(view)
        Signer(keystore, principal, "hash")  # its own private key loads (0600 kept)
        for other in set(SIGNERS.values()) - {principal}:
            keystore.public_key(other)
            with pytest.raises(KeystoreError, match="cannot read private key"):
                keystore.private_key(other)
