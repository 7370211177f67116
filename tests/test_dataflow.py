"""The dataflow declared once: the graph it gives, that every node wires exactly what is declared for
its role, and that a set whose consumer has no producer is refused before anything starts."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest
import yaml

from schemas.messages import WheelStates
from services import dataflow as df
from stack import keys
from stack.cli import main
from stack.compose import ComposeError, build_node, load, process_graph
from stack.dataflow import OPERATOR, Dataflow, Routes, Topic, Use

STEP = "compose/step125.yaml"


def test_the_default_set_has_every_node_and_edge():
    g = process_graph(load(STEP))
    ids = {n.id for n in g.nodes}
    assert ids == {"recorder", "sim", "estimator", "supervisor", "operator", *(f"drive.{i}" for i in range(7))}
    pairs = {(e.source.split(".")[0], e.target.split(".")[0], e.key.replace("/0/", "/{i}/")) for e in g.edges}
    assert ("sim", "drive", "wheels/state") in pairs and ("drive", "sim", "wheel/{i}/command") in pairs
    assert ("drive", "estimator", "wheel/{i}/command") in pairs and ("operator", "sim", "estop") in pairs
    # seven drives each read three keys and are read by two consumers; the sim, supervisor and operator the rest
    assert len(g.edges) == 7 * 3 + 7 * 2 + 2 + 4
    assert g.missing == []


def test_every_node_wires_exactly_what_its_role_declares(tmp_path):
    compose = load(STEP)
    for service, index, node_id in compose.node_ids():
        node = build_node(compose, service, index, tmp_path)
        try:
            role = importlib.import_module(compose.services[service].module).ROLE
            declared = {
                (u.topic.pattern, u.topic.type, u.delay, not u.latest) for u in df.FLOW.uses if u.consumer == role
            }
            wired = {(i.key, i.type, i.delay, i.waited) for i in node.inputs}
            assert wired == declared, node_id
            produced = {(t.key, t.type) for t in df.FLOW.topics if t.producer == role}
            assert {(o.key, o.type) for o in node.outputs} == produced, node_id
        finally:
            node.close()


def without(tmp_path: Path, service: str) -> Path:
    raw = yaml.safe_load(Path(STEP).read_text())
    del raw["services"][service]
    raw["vehicle"] = str(Path("compose", raw["vehicle"]).resolve())
    path = tmp_path / f"no-{service}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_a_consumer_without_its_producer_is_one_line_per_topic_and_exit_2(tmp_path, capsys):
    assert main(["graph", str(without(tmp_path, "sim"))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert any(
        "services.drive (drive) consumes wheels/state (WheelStates), but no service is the plant" in e for e in err
    )
    assert any("supervisor (supervisor) consumes body/state" in e for e in err)
    assert all("Traceback" not in e for e in err)


def test_a_set_without_a_watcher_still_loads_and_one_without_the_estimator_does_not(tmp_path):
    g = process_graph(load(without(tmp_path, "recorder")))
    assert g.missing == [] and "recorder" not in {n.id for n in g.nodes}
    # lockstep drives wait for the estimate of the tick before: without an estimator they would hang
    with pytest.raises(ComposeError, match="consumes slip/estimate"):
        load(without(tmp_path, "estimator"))


def test_graph_prints_json_and_draws_a_png(tmp_path, capsys):
    png = tmp_path / "graph.png"
    assert main(["graph", STEP, "--json", "--png", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"nodes", "edges", "missing"} <= set(out)
    assert {"source", "target", "key", "type", "period", "delay", "latest"} == set(out["edges"][0])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_flow_with_a_topic_twice_or_a_use_of_an_undeclared_one_is_refused():
    t = Topic("wheels/state", WheelStates, "plant")
    with pytest.raises(ValueError, match="more than once"):
        Dataflow(topics=(t, t), uses=())
    with pytest.raises(ValueError, match="undeclared"):
        Dataflow(topics=(), uses=(Use(t, "drive"),))
    with pytest.raises(KeyError, match="does not consume"):
        df.FLOW.use(df.BODY_STATE, df.DRIVE)


def test_a_claim_of_another_replica_than_the_key_says_is_forged():
    from schemas.messages import WheelCommand
    from stack.node import Input, forged

    inp = Input.of(df.FLOW, df.WHEEL_COMMAND, df.ESTIMATOR, "reports", count=7)
    honest = WheelCommand(tick=0, wheel=6, torque=0.0, v_ref=0.0, v=0.0, tau=0.0)
    assert forged(inp, "wheel/6/command", honest) is None
    assert forged(inp, "wheel/3/command", honest) == "wheel=6 on wheel/3/command"
    assert forged(inp, "wheel/6/command/extra", honest) is not None  # not the declared key at all
    plain = Input.of(df.FLOW, df.WHEEL_STATES, df.DRIVE, "state")  # no origin declared: nothing to check
    assert forged(plain, "wheels/state", honest) is None


def test_a_telemetry_entry_must_be_one_of_its_own_nodes_outputs():
    from schemas.messages import WheelCommand
    from stack.compose import owned_keys
    from stack.dataflow import foreign_entry

    owned = owned_keys(load(STEP))
    assert set(owned["drive.6"]) == {"wheel/6/command"} and set(owned["sim"]) == {"wheels/state", "body/state"}
    assert owned["recorder"] == {}  # it puts nothing: any entry of its own would be forged
    honest = WheelCommand(tick=0, wheel=6, torque=0.0, v_ref=0.0, v=0.0, tau=0.0)
    assert foreign_entry(owned["drive.6"], "wheel/6/command", honest) is None
    assert foreign_entry(owned["drive.3"], "wheel/6/command", honest) == "wheel/6/command is not one of its outputs"
    assert foreign_entry(owned["drive.3"], "wheel/3/command", honest) == "wheel=6 on wheel/3/command"
    state = WheelStates(tick=0, t=0.0, angle=[0.0], omega=[0.0], load=[0.0])
    assert foreign_entry(owned["drive.6"], "wheel/6/command", state) == (
        "wheel/6/command carries WheelStates, declared WheelCommand"
    )
    assert foreign_entry(None, "anything", state) is None  # a node outside the flow: unchecked


def test_every_key_travels_to_exactly_its_consumers_roles():
    """A role's one subscription hears each topic it uses and none it does not; an observer's
    pattern hears a topic whoever consumes it; the runtime's own keys travel as they are."""
    routes = Routes(df.FLOW)
    roles = df.FLOW.roles() - {OPERATOR}
    for topic in df.FLOW.topics:
        wire = routes.wire(topic.key.replace("{i}", "3"))
        assert keys.unroute(wire) == topic.key.replace("{i}", "3")
        assert keys.matches(routes.heard(topic.key.replace("{i}", "*")), wire)
        consumers = {u.consumer for u in df.FLOW.uses if u.topic == topic}
        hears = {role for role in roles if keys.matches(routes.inbox(role), wire)}
        assert hears == consumers, (topic.key, hears)
    for own in ("event/drive.3", "telemetry/sim", "run/start", "node/sim"):
        assert routes.wire(own) == own and routes.heard(own) == own
    # a node's wake-up is in its own inbox and no other role's
    assert keys.matches(routes.inbox("drive"), routes.wake("drive", "drive.3"))
    assert not keys.matches(routes.inbox("plant"), routes.wake("drive", "drive.3"))
    with pytest.raises(KeyError, match="no topic"):
        routes.wire("made/up")


def test_a_set_without_a_declared_dataflow_routes_every_key_to_every_node():
    routes = Routes()
    assert routes.wire("toy/gain") == "to.any./toy/gain"
    assert keys.matches(routes.inbox(None), routes.wire("toy/gain"))
    assert keys.matches(routes.inbox("plant"), routes.wire("wheels/state"))


def test_sub_chunk_wildcards_match_within_a_chunk_only():
    assert keys.matches("to$*.plant.$*/**", "to.estimator.plant./wheel/3/command")
    assert keys.matches("to$*.plant.$*/**", "to.plant./supervisor/status")
    assert not keys.matches("to$*.plant.$*/**", "to.plants./x")
    assert not keys.matches("to$*.plant.$*/**", "to.drive./plant./x")
    assert keys.unroute("toy/gain") == "toy/gain"
