"""Pictures of a diagram: DOT, Mermaid, SVG/PNG, and a rerun graph of the blocks.

A diagram is drawn as a block diagram: each block a box labelled with its name and type, its
inputs on the left side and its outputs on the right, each signal an arrow from an output port to
an input port, labelled by the output's name. Boxes run left to right in the layers of the
execution order: :func:`runner.graph.schedule` orders the blocks, a wire that runs forward in
that order (into an input read after its driver) is a forward wire, and a box's layer is its
topological generation over the forward wires. A wire that runs backward (into a block evaluated
earlier, which can only be an input its outputs do not read directly: a state's input) is a
feedback wire and is routed back, dashed. Subsystems are framed groups, or single boxes with
their exposed ports (``collapse=True``).

DOT and Mermaid text are always available. SVG and PNG come from Graphviz's ``dot`` program
where it is installed, otherwise from matplotlib with the same layers, so a picture is always
produced. An SVG carries the SHA-256 of the DOT text in a comment: a picture is current when
that hash matches the DOT drawn from its diagram now.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "GRAPH_ENTITY",
    "Box",
    "Picture",
    "Wire",
    "add_subcommand",
    "dot_hash",
    "graph_view",
    "layout",
    "log_graph",
    "picture",
    "picture_hash",
    "render",
    "run_subcommand",
    "to_dot",
    "to_mermaid",
]

GRAPH_ENTITY = "blockrun/graph"
"""Entity path of the diagram's graph in a recording (beside ``/blockrun/diagram``)."""

HASH_MARK = "blockrun-draw dot-sha256="


@dataclass
class Box:
    """One box: a block, or a collapsed subsystem (``type == "subsystem"``)."""

    id: str  # flat path: "ctrl.kf"
    type: str
    inputs: list[str]
    outputs: list[str]
    position: int = 0  # index in the execution order
    layer: int = 0

    @property
    def name(self) -> str:
        return self.id.rsplit(".", 1)[-1]

    @property
    def group(self) -> str:
        """The subsystem path the box sits in ("" at the top level)."""
        return self.id.rpartition(".")[0]


@dataclass
class Wire:
    src: str
    src_port: str
    dst: str
    dst_port: str
    feedback: bool = False


@dataclass
class Picture:
    """What a drawing shows: boxes, wires and subsystem frames ({path: label})."""

    name: str
    boxes: dict[str, Box]
    wires: list[Wire]
    groups: dict[str, str] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------
# System -> Picture
# ---------------------------------------------------------------------------------------------


def _subsystem_files(system) -> dict[str, str]:
    spec = getattr(system, "spec", None)
    if spec is None:
        return {}
    return {n: b.file for n, b in spec.blocks.items() if b.type == "subsystem" and b.file}


def _exposed_inputs(system) -> dict[str, str]:
    """Internal input "ctrl.acc_s.a" -> exposed "zs_ddot", for the top-level subsystems."""
    import yaml

    out: dict[str, str] = {}
    for sub, file in _subsystem_files(system).items():
        label = str(Path(system.file).parent / file) if system.file else file
        text = system.sources.get(label)
        try:
            data = yaml.safe_load(text) if text else None
        except yaml.YAMLError:
            data = None
        for pname, targets in ((data or {}).get("inputs") or {}).items():
            for t in [targets] if isinstance(targets, str) else list(targets or []):
                out[f"{sub}.{t}"] = str(pname)
    return out


def _exposed_outputs(system) -> dict[str, str]:
    """Internal output "ctrl.drs.u" -> exposed "u" (the first alias naming it)."""
    out: dict[str, str] = {}
    for alias in sorted(system.aliases, key=lambda a: a.count(".")):  # the outermost name first
        target, seen = alias, set()
        while target in system.aliases and target not in seen:
            seen.add(target)
            target = system.aliases[target]
        out.setdefault(target, alias)
    return out


def _positions(system) -> dict[str, int]:
    from .graph import schedule

    pos: dict[str, int] = {}
    for k, unit in enumerate(schedule(system)):
        pos.setdefault(unit.block, k)
    for k, name in enumerate(system.blocks):  # blocks without outputs
        pos.setdefault(name, len(pos) + k)
    return pos


def _entry_positions(system, pos: dict[str, int]) -> dict[str, int]:
    """Per top-level subsystem: the first position of a member driven from outside it (where the
    subsystem's inputs enter the execution order), else of any member."""
    out: dict[str, int] = {}
    for c in system.connections:
        sub = c.dst_block.split(".", 1)[0]
        if "." in c.dst_block and c.src_block.split(".", 1)[0] != sub:
            out[sub] = min(out.get(sub, pos[c.dst_block]), pos[c.dst_block])
    for name in system.blocks:
        sub = name.split(".", 1)[0]
        if "." in name and sub not in out:
            out[sub] = min(pos[n] for n in system.blocks if n.startswith(sub + "."))
    return out


def _collapsed_id(block: str, collapse: bool) -> str:
    return block.split(".", 1)[0] if collapse else block


def picture(system, collapse: bool = False, layers: str = "execution") -> Picture:
    """The boxes, wires and frames of ``system`` (a loaded :class:`runner.diagram.System`).

    Parameters
    ----------
    system : System
    collapse : bool
        Draw each top-level subsystem as one box with its exposed ports.
    layers : {"execution", "flow"}
        "execution": a wire is feedback when it runs backward in the execution order (the
        default, see the module's docstring). "flow": a wire is feedback when it closes a cycle
        of a depth-first walk from the sources along the signals (successors visited in
        execution order), which reads like a textbook loop: plant forward, controller back.
    """
    pos = _positions(system)
    exp_in, exp_out = (_exposed_inputs(system), _exposed_outputs(system)) if collapse else ({}, {})
    boxes: dict[str, Box] = {}
    entry = _entry_positions(system, pos) if collapse else {}
    for name, blk in system.blocks.items():
        bid = _collapsed_id(name, collapse)
        if bid != name:
            boxes.setdefault(bid, Box(bid, "subsystem", [], [], entry.get(bid, pos[name])))
        else:
            boxes[bid] = Box(bid, blk.type_name, list(blk.input_names()), list(blk.output_names()), pos[name])
    wires: list[Wire] = []
    for c in system.connections:
        src, dst = _collapsed_id(c.src_block, collapse), _collapsed_id(c.dst_block, collapse)
        if src == dst and src not in system.blocks:
            continue  # inside a collapsed subsystem
        sp, dp = c.src_port, c.dst_port
        if src != c.src_block:
            sp = exp_out.get(c.src, c.src).split(".", 1)[1]
            _add_port(boxes[src].outputs, sp)
        if dst != c.dst_block:
            dp = exp_in.get(c.dst, c.dst.split(".", 1)[1])
            _add_port(boxes[dst].inputs, dp)
        wires.append(Wire(src, sp, dst, dp))
    if layers == "flow":
        back = _back_edges(boxes, wires)
        for w in wires:
            w.feedback = (w.src, w.dst) in back
    elif layers == "execution":
        for w in wires:
            w.feedback = boxes[w.src].position >= boxes[w.dst].position
    else:
        raise ValueError(f"layers must be 'execution' or 'flow', not {layers!r}")
    _assign_layers(boxes, wires)
    files = _subsystem_files(system)
    groups = {}
    if not collapse:
        for bid in boxes:
            parts = bid.split(".")[:-1]
            for i in range(1, len(parts) + 1):
                g = ".".join(parts[:i])
                groups.setdefault(g, f"{g}: subsystem {files.get(g, '')}".strip())
    return Picture(system.name, boxes, wires, groups)


def _add_port(ports: list[str], name: str) -> None:
    if name not in ports:
        ports.append(name)


def _back_edges(boxes: dict[str, Box], wires: list[Wire]) -> set[tuple[str, str]]:
    """Edges closing a cycle of a depth-first walk (sources first, then in execution order)."""
    succ: dict[str, list[str]] = {b: [] for b in boxes}
    has_in = set()
    for w in wires:
        if w.dst not in succ[w.src]:
            succ[w.src].append(w.dst)
        has_in.add(w.dst)
    by_pos = sorted(boxes, key=lambda b: boxes[b].position)
    for targets in succ.values():
        targets.sort(key=lambda d: boxes[d].position)
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    back: set[tuple[str, str]] = set()
    for root in [b for b in by_pos if b not in has_in] + by_pos:
        if root in state:
            continue
        state[root] = 1
        stack = [(root, iter(succ[root]))]
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                back.add((node, nxt))
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(succ[nxt])))
    return back


def _assign_layers(boxes: dict[str, Box], wires: list[Wire]) -> None:
    """Topological generations of the forward wires."""
    from .graph import generations

    gens = generations(boxes, [(w.src, w.dst) for w in wires if not w.feedback])
    if gens is None:  # _back_edges marks a wire of every cycle as feedback
        raise ValueError("the forward wires of the picture form a cycle")
    for layer, members in enumerate(gens):
        for bid in members:
            boxes[bid].layer = layer


# ---------------------------------------------------------------------------------------------
# DOT and Mermaid
# ---------------------------------------------------------------------------------------------


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _h(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _port_table(ports: list[str], prefix: str) -> str:
    rows = "".join(f'<tr><td port="{prefix}{_h(p)}">{_h(p)}</td></tr>' for p in ports)
    return f'<td><table border="0" cellborder="1" cellspacing="0" cellpadding="2">{rows}</table></td>'


def _html_label(box: Box) -> str:
    """An HTML-like label: input cells on the left, name and type, output cells on the right."""
    title = f'<td cellpadding="4"><b>{_h(box.name)}</b><br/><i>{_h(box.type)}</i></td>'
    cells = (
        (_port_table(box.inputs, "i_") if box.inputs else "")
        + title
        + (_port_table(box.outputs, "o_") if box.outputs else "")
    )
    return (
        f'<<table border="1" cellborder="0" cellspacing="0" cellpadding="0" bgcolor="#f4f6fa">'
        f"<tr>{cells}</tr></table>>"
    )


def to_dot(pic: Picture) -> str:
    """Graphviz DOT text: boxes with port cells (HTML-like labels), subsystems as clusters, rankdir LR."""
    lines = [
        f"digraph {_q(pic.name)} {{",
        "  rankdir=LR; newrank=true; nodesep=0.25; ranksep=0.6;",
        '  node [shape=plain, fontname="Helvetica", fontsize=10];',
        '  edge [fontname="Helvetica", fontsize=8, arrowsize=0.6];',
    ]
    tree: dict[str, list[str]] = {}
    for bid, box in pic.boxes.items():
        tree.setdefault(box.group if box.group in pic.groups else "", []).append(bid)

    def emit(group: str, indent: str) -> None:
        for bid in tree.get(group, []):
            lines.append(f"{indent}{_q(bid)} [label={_html_label(pic.boxes[bid])}];")
        for sub in [g for g in pic.groups if g.rpartition(".")[0] == group and g != group]:
            lines.append(f"{indent}subgraph {_q('cluster_' + sub)} {{")
            lines.append(
                f'{indent}  label={_q(pic.groups[sub])}; style=rounded; color="#7a8699"; fontsize=10;'
            )
            emit(sub, indent + "  ")
            lines.append(f"{indent}}}")

    emit("", "  ")
    for w in pic.wires:
        attrs = f"label={_q(w.src_port)}"
        if w.feedback:
            attrs += ', constraint=false, style=dashed, color="#3b6db3"'
        lines.append(
            f"  {_q(w.src)}:{_q('o_' + w.src_port)}:e -> {_q(w.dst)}:{_q('i_' + w.dst_port)}:w [{attrs}];"
        )
    lines.append("}")
    return "\n".join(lines) + "\n"


def _mid(bid: str) -> str:
    return "b_" + re.sub(r"\W", "_", bid)


def to_mermaid(pic: Picture) -> str:
    """Mermaid ``flowchart LR`` text: boxes, subgraphs for subsystems, feedback wires dotted."""
    lines = ["flowchart LR"]
    tree: dict[str, list[str]] = {}
    for bid, box in pic.boxes.items():
        tree.setdefault(box.group if box.group in pic.groups else "", []).append(bid)

    def emit(group: str, indent: str) -> None:
        for bid in tree.get(group, []):
            box = pic.boxes[bid]
            lines.append(f'{indent}{_mid(bid)}["{box.name}<br/><i>{box.type}</i>"]')
        for sub in [g for g in pic.groups if g.rpartition(".")[0] == group and g != group]:
            lines.append(f'{indent}subgraph {_mid(sub)}_sub ["{pic.groups[sub]}"]')
            emit(sub, indent + "  ")
            lines.append(f"{indent}end")

    emit("", "  ")
    for w in pic.wires:
        arrow = "-.->" if w.feedback else "-->"
        lines.append(f'  {_mid(w.src)} {arrow}|"{w.src_port} → {w.dst_port}"| {_mid(w.dst)}')
    return "\n".join(lines) + "\n"


def dot_hash(dot_text: str) -> str:
    return hashlib.sha256(dot_text.encode("utf-8")).hexdigest()


def picture_hash(svg_text: str) -> str | None:
    """The DOT hash a blockrun SVG carries (None if it carries none)."""
    m = re.search(re.escape(HASH_MARK) + r"([0-9a-f]{64})", svg_text)
    return m.group(1) if m else None


# ---------------------------------------------------------------------------------------------
# Layout (matplotlib and rerun): layers as columns, subsystems as horizontal bands
# ---------------------------------------------------------------------------------------------

COL_W, BOX_W, PORT_H, GAP = 2.2, 1.5, 0.22, 0.3


def _box_height(box: Box) -> float:
    return 0.45 + PORT_H * max(len(box.inputs), len(box.outputs), 1)


def layout(pic: Picture) -> dict[str, tuple[float, float, float, float]]:
    """Box rectangles ``{id: (x, y, width, height)}`` (y grows downwards).

    Columns are the layers; within a column the boxes of one frame stay together, and each frame
    (the top level first, then the subsystems in order) has its own horizontal band, so a frame
    drawn around its boxes holds no other box.
    """
    order = [""] + sorted(pic.groups)
    bands: dict[str, dict[int, list[str]]] = {g: {} for g in order}
    for bid, box in sorted(pic.boxes.items(), key=lambda kv: (kv[1].layer, kv[1].position)):
        g = box.group if box.group in pic.groups else ""
        bands[g].setdefault(box.layer, []).append(bid)
    rects: dict[str, tuple[float, float, float, float]] = {}
    top = 0.0
    for g in order:
        height = 0.0
        for layer, members in bands[g].items():
            y = top + GAP * g.count(".") if g else top
            for bid in members:
                h = _box_height(pic.boxes[bid])
                rects[bid] = (layer * COL_W, y + (GAP if g else 0.0), BOX_W, h)
                y += h + GAP
            height = max(height, y - top)
        top += height + (2 * GAP if height else 0.0)
    return rects


def _port_xy(rect, ports: list[str], port: str, side: str) -> tuple[float, float]:
    x, y, w, h = rect
    k = ports.index(port) if port in ports else 0
    step = (h - 0.45) / max(len(ports), 1)
    return (x if side == "in" else x + w, y + 0.45 + step * (k + 0.5))


def _draw_matplotlib(pic: Picture, path: Path, fmt: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch, Rectangle

    matplotlib.rcParams["svg.hashsalt"] = "blockrun"
    matplotlib.rcParams["svg.fonttype"] = "none"  # text stays text: names are searchable
    rects = layout(pic)
    xmax = max((x + w for x, _, w, _ in rects.values()), default=1.0)
    ymax = max((y + h for _, y, _, h in rects.values()), default=1.0)
    n_back = sum(w.feedback for w in pic.wires)
    fig, ax = plt.subplots(figsize=(max(6.0, xmax * 1.1), max(3.0, (ymax + 0.3 * n_back) * 0.9)))
    for g, label in pic.groups.items():
        members = [
            rects[b] for b, box in pic.boxes.items() if box.group == g or box.group.startswith(g + ".")
        ]
        if members:
            x0 = min(r[0] for r in members) - 0.2
            y0 = min(r[1] for r in members) - 0.25
            x1 = max(r[0] + r[2] for r in members) + 0.2
            y1 = max(r[1] + r[3] for r in members) + 0.15
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="#7a8699", ls="-", lw=0.8))
            ax.text(x0 + 0.05, y0 + 0.05, label, fontsize=6, va="top", color="#4a5568")
    for bid, (x, y, w, h) in rects.items():
        box = pic.boxes[bid]
        ax.add_patch(
            FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02", fc="#f4f6fa", ec="#2d3748", lw=0.8)
        )
        ax.text(x + w / 2, y + 0.14, box.name, ha="center", va="center", fontsize=7, weight="bold")
        ax.text(x + w / 2, y + 0.32, box.type, ha="center", va="center", fontsize=5.5, style="italic")
        for side, ports in (("in", box.inputs), ("out", box.outputs)):
            for p in ports:
                px, py = _port_xy((x, y, w, h), ports, p, side)
                ax.text(
                    px + (0.05 if side == "in" else -0.05),
                    py,
                    p,
                    fontsize=5,
                    ha="left" if side == "in" else "right",
                    va="center",
                )
    _draw_wires(ax, pic, rects, ymax)
    ax.set_xlim(-0.4, xmax + 0.4)
    ax.set_ylim(ymax + 0.35 * (n_back + 1), -0.5)
    ax.set_axis_off()
    ax.set_title(pic.name, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format=fmt, metadata={"Date": None} if fmt == "svg" else None, dpi=150)
    plt.close(fig)


def _draw_wires(ax, pic: Picture, rects, ymax: float) -> None:
    lane = 0
    for w in pic.wires:
        sb, db = pic.boxes[w.src], pic.boxes[w.dst]
        x1, y1 = _port_xy(rects[w.src], sb.outputs, w.src_port, "out")
        x2, y2 = _port_xy(rects[w.dst], db.inputs, w.dst_port, "in")
        if w.feedback:  # out to the right, down below everything, back left, up into the input
            lane += 1
            yl = ymax + 0.3 * lane
            xs = [
                x1,
                x1 + 0.15 + 0.03 * lane,
                x1 + 0.15 + 0.03 * lane,
                x2 - 0.15 - 0.03 * lane,
                x2 - 0.15 - 0.03 * lane,
                x2,
            ]
            ys = [y1, y1, yl, yl, y2, y2]
            ax.plot(xs[:-1], ys[:-1], color="#3b6db3", lw=0.6, ls="--")
            ax.annotate(
                "",
                xy=(x2, y2),
                xytext=(xs[-2], ys[-2]),
                arrowprops={"arrowstyle": "-|>", "color": "#3b6db3", "lw": 0.6, "mutation_scale": 6},
            )
        else:
            ax.annotate(
                "",
                xy=(x2, y2),
                xytext=(x1, y1),
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": "#2d3748",
                    "lw": 0.6,
                    "mutation_scale": 6,
                    "shrinkA": 0,
                    "shrinkB": 0,
                },
            )
        ax.text(x1 + 0.04, y1 - 0.05, w.src_port, fontsize=4.5, color="#555555", ha="left", va="bottom")


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------


def _stamp_svg(svg: str, digest: str) -> str:
    comment = f"<!-- {HASH_MARK}{digest} (blockrun draw) -->\n"
    m = re.search(r"<svg\b", svg)
    return svg[: m.start()] + comment + svg[m.start() :] if m else comment + svg


def render(pic: Picture, path: str | Path, engine: str = "auto") -> str:
    """Write ``pic`` to ``path`` (.svg, .png, .dot, .gv or .mmd); returns the engine used.

    Parameters
    ----------
    engine : {"auto", "graphviz", "matplotlib"}
        "auto": Graphviz's ``dot`` program when it is on the PATH, else matplotlib.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    dot_text = to_dot(pic)
    if fmt in ("dot", "gv"):
        path.write_text(dot_text, encoding="utf-8")
        return "dot"
    if fmt == "mmd":
        path.write_text(to_mermaid(pic), encoding="utf-8")
        return "mermaid"
    if fmt not in ("svg", "png"):
        raise ValueError(f"cannot draw to {path.name}: use .svg, .png, .dot or .mmd")
    use_dot = engine == "graphviz" or (engine == "auto" and shutil.which("dot"))
    note = ""
    if use_dot:
        done = subprocess.run(
            ["dot", f"-T{fmt}"], input=dot_text.encode("utf-8"), capture_output=True, timeout=120, check=False
        )
        if done.returncode == 0:
            out = done.stdout
            if fmt == "svg":
                out = _stamp_svg(out.decode("utf-8"), dot_hash(dot_text)).encode("utf-8")
            path.write_bytes(out)
            return "graphviz"
        err = done.stderr.decode("utf-8", "replace").strip().splitlines()
        note = f" (Graphviz failed: {err[-1] if err else done.returncode})"
    _draw_matplotlib(pic, path, fmt)
    if fmt == "svg":
        path.write_text(_stamp_svg(path.read_text(encoding="utf-8"), dot_hash(dot_text)), encoding="utf-8")
    return "matplotlib" + note


# ---------------------------------------------------------------------------------------------
# The recording: the diagram as a rerun graph
# ---------------------------------------------------------------------------------------------


def graph_archetypes(system, collapse: bool = False) -> tuple[Any, Any]:
    """``(rr.GraphNodes, rr.GraphEdges)`` of ``system``: one node per box, laid out in layers.

    Node ids are the flat block paths, labels "name (type)", positions the columns and bands of
    :func:`layout` (in points); one directed edge per pair of connected boxes.
    """
    import rerun as rr

    pic = picture(system, collapse=collapse)
    rects = layout(pic)
    ids = list(pic.boxes)
    scale = 100.0
    positions = [
        ((rects[b][0] + rects[b][2] / 2) * scale, (rects[b][1] + rects[b][3] / 2) * scale) for b in ids
    ]
    labels = [f"{pic.boxes[b].name} ({pic.boxes[b].type})" for b in ids]
    nodes = rr.GraphNodes(node_ids=ids, labels=labels, positions=positions, show_labels=True)
    pairs = list(dict.fromkeys((w.src, w.dst) for w in pic.wires))
    edges = rr.GraphEdges(edges=pairs, graph_type="directed")
    return nodes, edges


def log_graph(rec, system, entity: str = GRAPH_ENTITY, collapse: bool = False) -> None:
    """Log the diagram's graph to the recording stream ``rec`` (static: it never changes)."""
    nodes, edges = graph_archetypes(system, collapse=collapse)
    rec.log(entity, nodes, edges, static=True)


def graph_view(entity: str = GRAPH_ENTITY, name: str = "block diagram"):
    """The blueprint view (``rrb.GraphView``) that shows :func:`log_graph`'s graph."""
    import rerun.blueprint as rrb

    return rrb.GraphView(origin=f"/{entity}", name=name)


# ---------------------------------------------------------------------------------------------
# blockrun draw DIAGRAM [-o FILE] [--collapse]
# ---------------------------------------------------------------------------------------------


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``blockrun draw`` on an argparse subparsers object."""
    p = subparsers.add_parser("draw", help="draw a diagram (SVG, PNG, DOT or Mermaid)")
    p.add_argument("diagram", help="the diagram YAML file")
    p.add_argument(
        "-o", "--output", metavar="FILE", help="FILE.svg, .png, .dot or .mmd (default: print the DOT text)"
    )
    p.add_argument("--collapse", action="store_true", help="draw each subsystem as one box")
    p.add_argument(
        "--layers",
        choices=("execution", "flow"),
        default="execution",
        help="columns from the execution order (default) or from the signal flow",
    )
    p.add_argument(
        "--engine",
        choices=("auto", "graphviz", "matplotlib"),
        default="auto",
        help="SVG/PNG renderer (auto: Graphviz's dot if installed, else matplotlib)",
    )
    p.add_argument(
        "--blocks",
        action="append",
        default=[],
        metavar="MODULE",
        help="import block types from this Python module (repeatable)",
    )
    return p


def run_subcommand(args) -> int:
    """Run ``blockrun draw``; a bad diagram raises DiagramError (the CLI prints it, exit 2)."""
    from .diagram import load

    system = load(Path(args.diagram), label=args.diagram)
    pic = picture(system, collapse=args.collapse, layers=args.layers)
    if not args.output:
        try:
            sys.stdout.write(to_dot(pic))
            sys.stdout.flush()
        except OSError as e:  # > /dev/full, a closed pipe: one line, no traceback at exit
            from .outdir import stdout_failed

            print(f"error: {stdout_failed(e)}", file=sys.stderr)
            return 1
        return 0
    suffix = Path(args.output).suffix.lower()
    if suffix not in (".svg", ".png", ".dot", ".gv", ".mmd"):
        print(
            f"error: {args.output}: cannot draw to {suffix or 'a file without suffix'}; "
            "use .svg, .png, .dot or .mmd",
            file=sys.stderr,
        )
        return 2
    if args.engine == "graphviz" and not shutil.which("dot"):
        print(
            "error: --engine graphviz: Graphviz's dot program is not installed; "
            "install graphviz or use --engine matplotlib",
            file=sys.stderr,
        )
        return 2
    try:
        engine = render(pic, args.output, engine=args.engine)
    except OSError as e:
        print(f"error: {args.output}: cannot write ({e.strerror}); check the path", file=sys.stderr)
        return 2
    print(f"wrote {args.output} ({len(pic.boxes)} boxes, {len(pic.wires)} wires; {engine})")
    return 0
