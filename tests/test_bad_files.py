"""Twenty broken compose and vehicle files: each is one line on stderr naming the problem, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from stack.cli import main

ROOT = Path(__file__).resolve().parent.parent
STEP = yaml.safe_load((ROOT / "compose/step125.yaml").read_text())
VEHICLE = yaml.safe_load((ROOT / "compose/vehicles/default.yaml").read_text())


def _set(doc: dict, path: str, value) -> dict:
    out = yaml.safe_load(yaml.safe_dump(doc))
    node = out
    *parents, last = path.split(".")
    for p in parents:
        node = node[int(p)] if isinstance(node, list) else node[p]
    if value is _DELETE:
        del node[last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return out


_DELETE = object()

COMPOSE_CASES = [
    ("unknown-top-field", lambda: _set(STEP, "speed", 3), "speed"),
    ("bad-mode", lambda: _set(STEP, "mode", "turbo"), "mode"),
    ("negative-rate", lambda: _set(STEP, "rates.control_hz", -200), "rates.control_hz"),
    ("rates-not-multiple", lambda: _set(STEP, "rates.control_hz", 300), "multiple"),
    ("no-services", lambda: _set(STEP, "services", {}), "services"),
    ("zero-replicas", lambda: _set(STEP, "services.drive.replicas", 0), "services.drive.replicas"),
    ("unknown-module", lambda: _set(STEP, "services.drive.module", "services.nope"), "cannot import"),
    ("unknown-setting", lambda: _set(STEP, "services.estimator.settings.methd", "proposed"), "methd"),
    ("bad-method", lambda: _set(STEP, "services.estimator.settings.method", "magic"), "method"),
    ("bad-twist", lambda: _set(STEP, "services.supervisor.settings.twist", [0.1, 0.2]), "twist"),
    ("bad-scene-kind", lambda: _set(STEP, "scene.kind", "stairs"), "scene.kind"),
    ("step-too-high", lambda: _set(STEP, "scene.step_height", 2.0), "scene.step_height"),
    ("edge-above-step", lambda: _set(_set(STEP, "scene.step_height", 0.03), "scene.edge_radius", 0.04), "edge_radius"),
    ("bad-restart", lambda: _set(STEP, "services.sim.restart", {"policy": "always"}), "restart.policy"),
    (
        "restartable-supervisor",
        lambda: _set(STEP, "services.supervisor.restart", {"policy": "on-failure"}),
        "supervisor.restart",
    ),
    ("missing-vehicle", lambda: _set(STEP, "vehicle", "vehicles/nope.yaml"), "nope.yaml"),
]
VEHICLE_CASES = [
    ("unknown-field", lambda: _set(VEHICLE, "colour", "red"), "colour"),
    ("negative-radius", lambda: _set(VEHICLE, "wheels.0.radius", -0.066), "wheels.0.radius"),
    ("string-mass", lambda: _set(VEHICLE, "body.mass", "heavy"), "body.mass"),
    ("no-wheels", lambda: _set(VEHICLE, "wheels", []), "wheels"),
    ("no-torque-limit", lambda: _set(VEHICLE, "motor.torque_limit", _DELETE), "motor.torque_limit"),
    ("not-yaml", None, "YAML"),
]


def _run(capsys, tmp_path, compose: dict, vehicle: dict | str | None = None) -> tuple[int, str]:
    (tmp_path / "vehicles").mkdir(exist_ok=True)
    if vehicle is not None:
        text = vehicle if isinstance(vehicle, str) else yaml.safe_dump(vehicle)
        (tmp_path / "vehicles/v.yaml").write_text(text)
        compose = _set(compose, "vehicle", "vehicles/v.yaml")
    elif compose.get("vehicle") == "vehicles/default.yaml":
        compose = _set(compose, "vehicle", str(ROOT / "compose/vehicles/default.yaml"))
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(compose))
    code = main(["up", str(path), "--run-dir", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize("name, make, needle", COMPOSE_CASES, ids=[c[0] for c in COMPOSE_CASES])
def test_broken_compose_file(capsys, tmp_path, name, make, needle):
    code, err = _run(capsys, tmp_path, make())
    assert code == 2 and "\n" not in err and needle in err, err
    assert not (tmp_path / "run").exists(), "nothing starts on a bad file"


@pytest.mark.parametrize("name, make, needle", VEHICLE_CASES, ids=[c[0] for c in VEHICLE_CASES])
def test_broken_vehicle_file(capsys, tmp_path, name, make, needle):
    vehicle = make() if make is not None else "wheels: [\n  - {radius: 0.066"
    code, err = _run(capsys, tmp_path, STEP, vehicle)
    assert code == 2 and "\n" not in err and needle in err, err
    assert not (tmp_path / "run").exists()


def test_at_least_twenty_cases():
    assert len(COMPOSE_CASES) + len(VEHICLE_CASES) >= 20  # the issue asks for 20


def test_every_mistake_of_a_file_is_listed_in_one_go(capsys, tmp_path):
    top = _set(_set(STEP, "speed", 3), "mode", "turbo")
    code, err = _run(capsys, tmp_path, top)
    assert code == 2 and "speed" in err and "mode" in err and len(err.splitlines()) == 2, err
    services = _set(_set(STEP, "services.estimator.settings.methd", "x"), "services.supervisor.settings.twist", [1])
    vehicle = _set(_set(VEHICLE, "colour", "red"), "body.mass", "heavy")
    code, err = _run(capsys, tmp_path, _set(services, "scene.kind", "stairs"), vehicle)
    lines = err.splitlines()
    for needle in ("methd", "twist", "colour", "body.mass", "scene.kind"):
        assert sum(needle in line for line in lines) == 1, (needle, err)
    assert code == 2 and all(line.startswith("holostep: ") or ".yaml" in line for line in lines), err
    assert not (tmp_path / "run").exists()
