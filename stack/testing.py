"""A node under test with no transport: built as the runtimes build it, stepped on scripted inputs.

dora's `MockNode` and Drake's fixed input ports play this part there: a node's tests should hand it
inputs and read its outputs and events, not rebuild its context by hand, so that a test builds the
same node a run does (its settings validated and checked with the whole file).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stack.compose import build_node, load
from stack.node import Node, Outputs


@dataclass
class Harness:
    node: Node
    events: list[tuple[str, str, dict[str, Any]]] = field(default_factory=list)  # (kind, level, data)

    def __post_init__(self) -> None:
        self.node.emit = self._emit

    def _emit(self, kind: str, text: str = "", level: str = "info", tick: int | None = None, **data: Any) -> None:
        self.events.append((kind, level, data))

    def step(self, tick: int, **inputs: Any) -> Outputs:
        """One step; an input not given is missing (None), as a runtime hands one that did not come."""
        names = [inp.name for inp in self.node.inputs]
        unknown = set(inputs) - set(names)
        if unknown:
            raise KeyError(f"{self.node.ctx.node_id} has no input {', '.join(sorted(unknown))}; it has {names}")
        return self.node.step(tick, {name: inputs.get(name) for name in names})

    def kinds(self) -> list[str]:
        return [kind for kind, _, _ in self.events]

    def start(self) -> Harness:
        """The lifecycle up to the first step, as the runtimes drive it: configure, then activate."""
        self.node.configure()
        self.node.activate()
        return self

    def stop(self) -> None:
        try:
            self.node.deactivate()
        finally:
            self.node.close()


def harness(
    compose_file: str | Path,
    service: str,
    run_dir: Path,
    index: int = 0,
    sets: Iterable[str] = (),
    **settings: Any,
) -> Harness:
    """The service's node from a compose file, `--set`s and then `settings` (its own fields) applied."""
    own = [f"{service}.{name}={json.dumps(value)}" for name, value in settings.items()]  # JSON is YAML
    return Harness(build_node(load(compose_file, [*sets, *own]), service, index, run_dir))
