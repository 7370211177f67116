"""`holostep graph`: a process set's dataflow as text and as a picture.

Columns follow the edges that run within one tick (delay 0), which form a chain from the plant's
state to the last consumer of it; the delayed edges close the loop back to the left and are drawn
dashed, since they are what lockstep waits a tick for.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from stack.dataflow import OPERATOR, Graph


def text(g: Graph) -> str:
    """One line per edge group: a topic from one service to another, its replicas collapsed."""
    service = {n.id: n.service for n in g.nodes}
    groups: dict[tuple, set[str]] = defaultdict(set)
    for e in g.edges:
        every = "when sent" if e.period is None else ("every tick" if e.period == 1 else f"every {e.period} ticks")
        when = "newest, not waited for" if e.latest else f"delay {e.delay}"
        groups[(service[e.source], service[e.target], e.type, every, when)].add(e.key)
    lines = [f"{len(g.nodes)} nodes, {len(g.edges)} edges"]
    for n in g.nodes:
        lines.append(f"  node {n.id:<14} {n.role or '(no role)'}")
    for (src, dst, typ, every, when), ks in sorted(groups.items()):
        shown = next(iter(ks)) if len(ks) == 1 else f"{min(ks)} .. {max(ks)} ({len(ks)} keys)"
        lines.append(f"  {src:>10} -> {dst:<10} {shown:<38} {typ:<17} {every}, {when}")
    return "\n".join(lines)


def columns(g: Graph) -> dict[str, int]:
    """Each node's column: the longest chain of same-tick edges that leads to it; operators at -1."""
    col = {n.id: 0 for n in g.nodes}
    same_tick = [e for e in g.edges if e.delay == 0 and not e.latest]
    for _ in range(len(g.nodes)):  # relax: a chain is at most as long as there are nodes
        changed = False
        for e in same_tick:
            if col[e.target] < col[e.source] + 1:
                col[e.target], changed = col[e.source] + 1, True
        if not changed:
            break
    unlinked = [n.id for n in g.nodes if not any(n.id in (e.source, e.target) for e in g.edges)]
    last = max(col.values(), default=0) + 1
    col.update({nid: last for nid in unlinked})  # watchers of everything (the recorder) on the right
    if OPERATOR in col:
        col[OPERATOR] = -1
    return col


def draw(g: Graph, out: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")  # no display needed, the picture goes to a file
    import matplotlib.pyplot as plt
    import networkx as nx

    col = columns(g)
    rows: dict[int, list[str]] = defaultdict(list)
    for n in g.nodes:
        rows[col[n.id]].append(n.id)
    pos = {nid: (c, -k + (len(ids) - 1) / 2) for c, ids in rows.items() for k, nid in enumerate(ids)}
    dg = nx.DiGraph()
    dg.add_nodes_from(n.id for n in g.nodes)
    fig, ax = plt.subplots(figsize=(11, 7))
    for dashed in (False, True):
        edges = [(e.source, e.target) for e in g.edges if (e.delay > 0 or e.latest) == dashed]
        nx.draw_networkx_edges(
            dg,
            pos,
            edgelist=edges,
            ax=ax,
            style="dashed" if dashed else "solid",
            alpha=0.5,
            edge_color="tab:red" if dashed else "tab:blue",
            arrows=True,
            connectionstyle="arc3,rad=0.08",
            node_size=1800,
        )
    nx.draw_networkx_nodes(dg, pos, ax=ax, node_size=1800, node_color="white", edgecolors="black")
    nx.draw_networkx_labels(dg, pos, ax=ax, font_size=8)
    keys = {}
    for e in g.edges:  # one label per service pair and type, placed on the first of its edges
        keys.setdefault((e.source.split(".")[0], e.target.split(".")[0], e.type), (e.source, e.target))
    labels = {pair: typ for (_, _, typ), pair in keys.items()}
    nx.draw_networkx_edge_labels(dg, pos, edge_labels=labels, ax=ax, font_size=7, label_pos=0.3)
    ax.set_title(f"{title}: solid = same tick; dashed = a tick late, or the newest (side channels)")
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
