"""Process sets (`compose/*.yaml`): the model, `--set` overrides, and one-line errors.

The stack knows nothing of wheels: `scene` and each service's `settings` are opaque
here and validated by the service module that owns them (its `Settings` model and
optional `check(compose)`), so a typo anywhere still fails before a process starts.
"""

from __future__ import annotations

import importlib
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any, Literal

import pydantic
import yaml
from pydantic import BaseModel, ConfigDict, Field

from schemas.messages import RunInfo
from stack import dataflow
from stack.node import Input, Node, NodeContext


class ComposeError(Exception):
    """User mistakes in a compose file or a --set: one line each, every one found, exit 2, no traceback."""


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Restart(Strict):
    policy: Literal["no", "on-failure"] = "no"
    max_restarts: int = Field(3, ge=0)


class Service(Strict):
    module: str = Field(description="python module with Settings and build(ctx)")
    replicas: int = Field(1, ge=1, le=64)
    priority: int | None = Field(
        None,
        ge=1,
        le=99,
        description="SCHED_FIFO priority of its processes (needs root or CAP_SYS_NICE); None: default",
    )
    period: int = Field(
        1, ge=1, le=1000, description="control ticks between its steps; its consumers read its newest step"
    )
    settings: dict[str, Any] = Field(default_factory=dict)
    restart: Restart = Field(default_factory=Restart)
    host: str = "local"
    user: str | None = Field(
        None, description="OS user its processes run as (holostep up as root); default: the launcher's"
    )
    role: str | None = Field(None, description="the dataflow role its module plays (set by the loader)")


class Router(Strict):
    embedded: bool = Field(True, description="open a router inside the launcher; else use endpoints")
    endpoints: list[str] = Field(default_factory=list, description="zenoh endpoints, e.g. tcp/127.0.0.1:7447")
    port: int | None = Field(None, ge=1, le=65535, description="embedded router's loopback port; free one if unset")
    session: Literal["client", "peer"] = Field(
        "client", description="nodes' zenoh mode: clients of the router, or peers that link to each other"
    )
    multicast: bool = Field(False, description="multicast scouting; off so runs on one network stay apart")
    secure: bool = Field(False, description="usrpwd per node and a default-deny ACL from the nodes' declarations")
    priority: int | None = Field(
        None, ge=1, le=99, description="SCHED_FIFO priority of the launcher, which hosts the embedded router"
    )
    hosts: dict[str, str] = Field(
        default_factory=dict,
        description="host name -> the endpoint its router listens on for the other hosts, e.g. tcp/10.0.0.1:7447",
    )

    @pydantic.model_validator(mode="after")
    def _secure_needs_own_router(self) -> Router:
        if self.secure and not self.embedded:
            raise ValueError("secure needs embedded: true (the launcher writes the router's access control)")
        if self.secure and self.session == "peer":
            raise ValueError("secure needs session: client (peers link to each other past the router's ACL)")
        if self.hosts and not self.embedded:
            raise ValueError("hosts needs embedded: true (each host's launcher opens its own router)")
        if self.priority is not None and not self.embedded:
            raise ValueError("priority needs embedded: true (it is the launcher's, which hosts the router)")
        return self


class Rates(Strict):
    control_hz: float = Field(200.0, gt=0, le=10000)
    physics_hz: float = Field(1000.0, gt=0, le=100000)
    telemetry_ticks: int = Field(
        10, ge=1, le=1000, description="ticks of each node's outputs batched into one message to the recorder"
    )


class Timeouts(Strict):
    ready_s: float = Field(60.0, gt=0, description="every node's liveliness token must be up by then")
    lockstep_s: float = Field(5.0, gt=0, description="a missing lockstep input past this is a fault")
    first_tick_s: float = Field(30.0, gt=0, description="the same for tick 0, which waits for start-up")
    stop_s: float = Field(3.0, gt=0, description="grace between SIGTERM and SIGKILL on shutdown")
    lease_s: float = Field(
        0.5, ge=0.1, le=60, description="zenoh link lease: a hung node loses its liveliness token after this"
    )

    @property
    def lease_ms(self) -> int:
        return round(self.lease_s * 1000)


class Compose(Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$")
    robot: str | None = Field(None, pattern=r"^[A-Za-z0-9_-]+$", description="namespace; default: the name")
    mode: Literal["lockstep", "realtime"] = "lockstep"
    seed: int = 0
    rates: Rates = Field(default_factory=Rates)
    router: Router = Field(default_factory=Router)
    timeouts: Timeouts = Field(default_factory=Timeouts)
    vehicle: str | None = Field(None, description="vehicle file, relative to the compose file")
    scene: dict[str, Any] = Field(default_factory=dict)
    dataflow: str | None = Field(
        None, description="module whose FLOW declares every key (stack.dataflow): producers are checked, graph drawn"
    )
    services: dict[str, Service] = Field(min_length=1)
    source: str = Field("", description="the file this was loaded from (set by the loader)")

    @pydantic.model_validator(mode="after")
    def _hosts_known(self) -> Compose:
        if self.router.hosts:
            for name, svc in self.services.items():
                if svc.host not in self.router.hosts:
                    known = ", ".join(self.router.hosts)
                    raise ValueError(f"services.{name}.host {svc.host!r} is not in router.hosts ({known})")
        return self

    def primary_host(self) -> str | None:
        """The host of the first-listed service (the recorder): its launcher starts the run."""
        return next(iter(self.services.values())).host if self.router.hosts else None

    @property
    def robot_name(self) -> str:
        return self.robot or self.name

    def run_info(self, run_dir: Path) -> RunInfo:
        """What run/start says, the same from the launcher and in one process: the run is its directory's name."""
        return RunInfo(
            run=run_dir.name,
            robot=self.robot_name,
            mode=self.mode,
            seed=self.seed,
            control_hz=self.rates.control_hz,
            nodes=[n for _, _, n in self.node_ids()],
        )

    def node_ids(self) -> list[tuple[str, int, str]]:
        """(service, index, node id) in start order."""
        out = []
        for name, svc in self.services.items():
            for i in range(svc.replicas):
                out.append((name, i, name if svc.replicas == 1 else f"{name}.{i}"))
        return out


def apply_set(raw: dict[str, Any], assignment: str) -> None:
    """`section.key=value`; the value is YAML. A service name as first segment means its settings."""
    path, sep, text = assignment.partition("=")
    if not sep or not path:
        raise ComposeError(f"--set {assignment!r}: expected dotted.key=value")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ComposeError(f"--set {assignment!r}: value is not YAML ({exc.problem})") from None
    parts = path.split(".")
    services = raw.get("services") or {}
    if parts[0] in services and parts[0] not in Compose.model_fields:
        if len(parts) > 1 and parts[1] in Service.model_fields and parts[1] != "settings":
            parts = ["services", *parts]
        else:
            parts = ["services", parts[0], "settings", *parts[1:]]
    elif parts[0] not in Compose.model_fields:
        allowed = ", ".join(sorted([*Compose.model_fields, *services]))
        raise ComposeError(f"--set {path}: no section {parts[0]!r}; allowed: {allowed}")
    node = raw
    for part in parts[:-1]:
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ComposeError(f"--set {path}: {part!r} is not a section")
        node = nxt
    node[parts[-1]] = value


def load(path: str | Path, sets: list[str] = ()) -> Compose:
    path = Path(path)
    if not path.is_file():
        raise ComposeError(f"{path}: no such compose file")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark else ""
        raise ComposeError(f"{path}:{where} not valid YAML ({getattr(exc, 'problem', exc)})") from None
    if not isinstance(raw, dict):
        raise ComposeError(f"{path}: expected a mapping at the top level")
    for assignment in sets:
        apply_set(raw, assignment)
    problems: list[str] = []  # every part is checked, so one run of the command shows every mistake
    raw = {**raw, "source": str(path.resolve())}
    valid = True
    try:
        compose: Compose | None = Compose.model_validate(raw)
    except pydantic.ValidationError as exc:
        problems += [f"{path}: {line}" for line in describe_all(exc)]
        compose, valid = _without_mistakes(raw, exc), False
    if compose is not None and compose.vehicle is not None:
        vehicle = (path.parent / compose.vehicle).resolve()
        compose = compose.model_copy(update={"vehicle": str(vehicle)})
    services = compose.services if compose is not None else {}
    roles: dict[str, tuple[str | None, int]] = {}
    for name, svc in services.items():
        try:
            module = service_module(path, name, svc)
        except ComposeError as exc:
            problems.append(str(exc))
            continue
        roles[name] = (role_of(module), svc.replicas)
        svc.role = roles[name][0]  # kept in the model: a worker reads roles without importing every service
        try:
            module.Settings.model_validate(svc.settings)
        except pydantic.ValidationError as exc:
            problems += [f"{path}: services.{name}.settings.{line}" for line in describe_all(exc, module.Settings)]
            continue  # a module's check may take its settings as valid
        check = getattr(module, "check", None)
        if check is not None and compose is not None:
            try:
                check(compose)
            except ValueError as exc:
                problems += [f"{path}: {line}" for line in str(exc).splitlines()]
    if compose is not None:
        problems += [f"{path}: {line}" for line in period_problems(compose, roles)]
    if valid and compose is not None and compose.dataflow is not None and len(roles) == len(compose.services):
        # the whole set's wiring: not judged on a file with services left out
        problems += [f"{path}: {line}" for line in flow_problems(compose.dataflow, roles)]
    if problems:
        raise ComposeError("\n".join(dict.fromkeys(problems)))  # a check two services share says it once
    assert valid and compose is not None  # no problems: the file validated
    return compose


def _without_mistakes(raw: dict[str, Any], exc: pydantic.ValidationError) -> Compose | None:
    """The file with its wrong top-level fields at their defaults and its malformed services left out,
    so the services' settings and checks still run and every mistake is listed at once; None if
    even that does not validate. Never returned as the loaded file."""
    locs = [err["loc"] for err in exc.errors() if err["loc"]]
    wrong = {loc[0] for loc in locs} - {"services", "source"}
    bad_services = {loc[1] for loc in locs if loc[0] == "services" and len(loc) > 1}
    trimmed = {k: v for k, v in raw.items() if k not in wrong}
    if "name" in wrong:
        trimmed["name"] = "unnamed"  # required, so it has no default to fall back on
    if isinstance(raw.get("services"), dict):
        trimmed["services"] = {n: e for n, e in raw["services"].items() if n not in bad_services}
    try:
        return Compose.model_validate(trimmed)
    except pydantic.ValidationError:
        return None


def flow_problems(module: str, roles: dict[str, tuple[str | None, int]]) -> list[str]:
    """What the declared dataflow says is wrong with this set: an unknown role, a consumer without a producer."""
    try:
        flow = dataflow.load_flow(module)
    except (ImportError, ValueError) as exc:
        return [f"dataflow: {exc}"]
    known = flow.roles()
    wrong = [f"services.{n}: role {r!r} is not in {module}" for n, (r, _) in roles.items() if r and r not in known]
    return [*wrong, *dataflow.graph(flow, roles).missing]


def period_problems(compose: Compose, roles: dict[str, tuple[str | None, int]]) -> list[str]:
    """Services of one role must step alike: their consumers read the role's keys at one period."""
    by_role: dict[str, dict[str, int]] = {}
    for name, (role, _) in roles.items():
        if role is not None:
            by_role.setdefault(role, {})[name] = compose.services[name].period
    try:
        fixed = set(dataflow.load_flow(compose.dataflow).every_tick) if compose.dataflow else set()
    except (ImportError, ValueError):
        fixed = set()  # flow_problems says why
    unplaced = [
        f"services.{n}.period: {compose.services[n].period}, but only a service with a role in a declared "
        "dataflow may step slower: its consumers learn its period from there"
        for n, (role, _) in roles.items()
        if compose.services[n].period != 1 and (role is None or compose.dataflow is None)
    ]
    problems = unplaced + [
        f"services.{n}.period: {p}, but {role} steps every control tick (period 1) in {compose.dataflow}"
        for role, periods in by_role.items()
        if role in fixed
        for n, p in periods.items()
        if p != 1
    ]
    return problems + [
        f"services: {', '.join(f'{n}.period {p}' for n, p in periods.items())}: one role ({role}), one period"
        for role, periods in by_role.items()
        if len(set(periods.values())) > 1
    ]


def role_periods(compose: Compose) -> dict[str, int]:
    """Each role's period, as its services declare it (load has checked they agree)."""
    return {
        role: svc.period for name, svc in compose.services.items() if (role := service_role(compose, name)) is not None
    }


def finishers(compose: Compose) -> set[str] | None:
    """The node ids whose run.finished ends the run: the declared finisher role's; None without one."""
    if compose.dataflow is None:
        return None
    role = dataflow.load_flow(compose.dataflow).finisher
    if role is None:
        return None
    return {node_id for service, _, node_id in compose.node_ids() if service_role(compose, service) == role}


def routes(compose: Compose) -> dataflow.Routes:
    """Where the set's keys travel: by the declared dataflow's consumers, or to every node without one."""
    return dataflow.Routes(dataflow.load_flow(compose.dataflow) if compose.dataflow else None)


def owned_keys(compose: Compose) -> dict[str, dict[str, dataflow.Topic] | None] | None:
    """Each node's own output keys from the declared dataflow (what its telemetry may carry); None without one."""
    if compose.dataflow is None:
        return None
    roles = {name: (service_role(compose, name), svc.replicas) for name, svc in compose.services.items()}
    return dataflow.owned_keys(dataflow.load_flow(compose.dataflow), roles)


def process_graph(compose: Compose) -> dataflow.Graph:
    """The loaded set's nodes and edges from its declared dataflow (load has checked both exist)."""
    if compose.dataflow is None:
        raise ComposeError(f"{compose.source}: no dataflow declared (add `dataflow: services.dataflow`)")
    roles = {name: (service_role(compose, name), svc.replicas) for name, svc in compose.services.items()}
    return dataflow.graph(dataflow.load_flow(compose.dataflow), roles, role_periods(compose))


def role_of(module: ModuleType) -> str | None:
    """The dataflow role a service module plays (its ROLE); None for a module outside the flow."""
    return getattr(module, "ROLE", None)


def service_role(compose: Compose, service: str) -> str | None:
    return compose.services[service].role


def build_node(compose: Compose, service: str, index: int, run_dir: Path) -> Node:
    """A service's node, replica `index`, with its settings validated: what both runtimes step."""
    spec = compose.services[service]
    module = importlib.import_module(spec.module)
    ctx = NodeContext(
        service=service,
        index=index,
        replicas=spec.replicas,
        settings=module.Settings.model_validate(spec.settings),
        run_dir=run_dir,
        mode=compose.mode,
        control_hz=compose.rates.control_hz,
        physics_hz=compose.rates.physics_hz,
        seed=compose.seed,
        vehicle=compose.vehicle,
        scene=compose.scene,
        restarted=frozenset(n for n, s in compose.services.items() if s.restart.policy == "on-failure"),
        period=spec.period,
    )
    node = module.build(ctx)
    periods = role_periods(compose)  # the runtime's to know: a node declares only what it reads
    node.inputs = [_at_period(inp, periods.get(inp.producer, 1)) for inp in node.inputs]
    return node


def _at_period(inp: Input, period: int) -> Input:
    """The input of a producer stepping every `period` ticks; its realtime deadman counts the producer's
    periods, or a slower producer's every message would be stale before its next."""
    return replace(inp, period=period, max_age=None if inp.max_age is None else inp.max_age * period)


def service_module(path: Path, name: str, svc: Service) -> ModuleType:
    try:
        module = importlib.import_module(svc.module)
    except ImportError as exc:
        raise ComposeError(f"{path}: services.{name}.module: cannot import {svc.module!r} ({exc})") from None
    if not hasattr(module, "Settings") or not hasattr(module, "build"):
        raise ComposeError(f"{path}: services.{name}.module: {svc.module!r} has no Settings and build(ctx)")
    return module


def describe_all(exc: pydantic.ValidationError, model: type[BaseModel] | None = None) -> list[str]:
    """Every error as `field.path: what is wrong (given: value)`; with the model that was validated,
    an unknown field also lists the allowed ones."""
    return [_describe(err, model or (Compose if exc.title == "Compose" else None)) for err in exc.errors()]


def _describe(err: Any, model: type[BaseModel] | None) -> str:
    loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = "unknown field"
        parent = _model_at(model, err["loc"][:-1]) if model is not None else None
        if parent is not None:
            msg += f"; allowed: {', '.join(parent.model_fields)}"
    elif "input" in err and err["type"] != "missing" and not isinstance(err["input"], dict):
        msg += f" (given: {err['input']!r})"
    return f"{loc}: {msg}"


def _model_at(model: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model that owns `loc`, to list the allowed fields beside an unknown one."""
    parts = list(loc)
    while parts:
        part = parts.pop(0)
        if model is Compose and part == "services":
            if not parts:
                return None
            parts.pop(0)  # the service's name
            model = Service
            continue
        field = model.model_fields.get(part) if isinstance(part, str) else None
        ann = field.annotation if field is not None else None
        if not (isinstance(ann, type) and issubclass(ann, BaseModel)):
            return None
        model = ann
    return model
