"""Compose files and --set: every user mistake is one line naming the file and the field, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from stack.compose import ComposeError, load
from tests.helpers import holostep

TOY = "tests/compose/toy.yaml"


def _write(tmp_path, text: str):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def test_missing_file_is_one_line_exit_2():
    res = holostep("up", "compose/missing.yaml")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "compose/missing.yaml" in res.stderr
    assert "Traceback" not in res.stderr + res.stdout


def test_unknown_field_is_one_line_exit_2(tmp_path):
    path = _write(tmp_path, Path(TOY).read_text() + "colour: blue\n")
    res = holostep("up", str(path))
    assert res.returncode == 2
    line = res.stderr.strip()
    assert "\n" not in line and "colour" in line and "unknown field" in line and str(path) in line
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize(
    "text, needle",
    [
        ("name: x\nservices: {a: {module: tests.toy_nodes, replicas: 0}}\n", "services.a.replicas"),
        ("name: x\nservices: {a: {module: no.such.module}}\n", "cannot import"),
        ("name: x\nmode: fast\nservices: {plant: {module: tests.toy_nodes}}\n", "mode"),
        (
            "name: x\nservices: {plant: {module: tests.toy_nodes, settings: {tick: 3}}}\n",
            "services.plant.settings.tick",
        ),
        ("name: [\n", "not valid YAML"),
        ("- 1\n", "mapping"),
        ("name: x\nservices: {}\n", "services"),
    ],
)
def test_bad_files_name_the_field(tmp_path, text, needle):
    with pytest.raises(ComposeError) as err:
        load(_write(tmp_path, text))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_set_addresses_sections_and_service_settings():
    c = load(TOY, ["plant.ticks=50", "rates.control_hz=250", "seed=7", "agent.replicas=3"])
    assert c.services["plant"].settings["ticks"] == 50
    assert c.rates.control_hz == 250 and c.seed == 7 and c.services["agent"].replicas == 3


def test_set_values_are_yaml():
    c = load(TOY, ["scene.weights=[0.2, 0.1, 0.3]", "scene.direction=backward"])
    assert c.scene == {"weights": [0.2, 0.1, 0.3], "direction": "backward"}


def test_service_settings_are_validated_by_the_service():
    with pytest.raises(ComposeError, match="services.plant.settings.extra"):
        load(TOY, ["plant.extra=1"])


@pytest.mark.parametrize("bad", ["nokey", "=3", "nosection.x=1", "rates.control_hz=-5"])
def test_bad_set_is_a_compose_error(bad):
    with pytest.raises(ComposeError):
        load(TOY, [bad])


def test_a_file_with_several_mistakes_lists_every_one_in_one_go(tmp_path):
    """A wrong top-level field does not hide the scene's or the services' mistakes: a person fixes
    the file once, not once per run of the command."""
    text = Path("compose/step125.yaml").read_text()
    for old, new in [
        ("name: step125", "name: step 125"),
        ("mode: lockstep", "mode: lockstp"),
        ("control_hz: 200", "control_hz: -5"),
        ("step_height: 0.125", "step_height: tall"),
        ("method: proposed", "method: propsed, colour: blue"),
        ("speed: 0.25", "speed: fast"),
        ("vehicle: vehicles/default.yaml", f"vehicle: {Path('compose/vehicles/default.yaml').resolve()}"),
    ]:
        assert old in text
        text = text.replace(old, new)
    res = holostep("up", str(_write(tmp_path, text)), "--run-dir", str(tmp_path / "run"))
    assert res.returncode == 2 and "Traceback" not in res.stderr + res.stdout
    lines = res.stderr.strip().splitlines()
    for field in ("name", "mode", "rates.control_hz", "scene.step_height", "services.estimator.settings.method",
                  "services.estimator.settings.colour", "services.supervisor.settings.speed"):  # fmt: skip
        assert sum(f": {field}: " in line for line in lines) == 1, (field, lines)
    assert len(lines) == 7, lines
    assert "allowed: method," in next(line for line in lines if "colour" in line)


def test_the_plant_and_the_drives_step_every_tick_and_the_others_may_not():
    c = load("compose/step125.yaml", ["supervisor.period=2", "estimator.period=4"])
    assert (c.services["supervisor"].period, c.services["estimator"].period) == (2, 4)
    with pytest.raises(ComposeError) as err:
        load("compose/step125.yaml", ["sim.period=2", "drive.period=3", "supervisor.period=0"])
    lines = str(err.value).splitlines()
    assert any("services.sim.period: 2" in line and "every control tick" in line for line in lines), lines
    assert any("services.drive.period: 3" in line for line in lines), lines
    assert any("services.supervisor.period" in line and "greater than or equal to 1" in line for line in lines), lines


def test_a_service_outside_the_dataflow_cannot_be_slowed_and_a_remote_router_has_no_priority():
    with pytest.raises(ComposeError) as err:
        load("tests/compose/sim_standins.yaml", ["sim.period=3"])
    assert "services.sim.period: 3" in str(err.value) and "declared dataflow" in str(err.value)
    with pytest.raises(ComposeError) as err:
        remote = ["router.embedded=false", 'router.endpoints=["tcp/127.0.0.1:7447"]']
        load("compose/flat.yaml", [*remote, "router.priority=5"])
    assert "priority needs embedded: true" in str(err.value)
