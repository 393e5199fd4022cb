"""One meshcat viewer handle: in process (static HTML, tests) or served on localhost.

Every ``show_*`` function of :mod:`rotri_exec.viz` takes a ``meshcat.Visualizer``. Two ways
to get one:

- :func:`offline_viewer` records the scene in process, with the meshcat server's own scene
  tree and static-HTML writer (no zmq, no port, no subprocess): for ``--html`` exports,
  screenshots and tests.
- :func:`server_viewer` starts meshcat's zmq/websocket server on 127.0.0.1 (for
  ``rotri-exec view``); :func:`close_viewer` stops it.

Paths are relative to meshcat's ``/meshcat`` root: ``vis["robot/left_link3_capsule1"]``
is ``/meshcat/robot/left_link3_capsule1`` in the tree; :func:`scene_paths` lists them
without the root (``/robot/left_link3_capsule1``).
"""

from __future__ import annotations

import base64
import contextlib
import io
import logging
import re
from pathlib import Path

import meshcat
import numpy as np
import umsgpack
from meshcat.path import Path as MeshcatPath
from meshcat.servers.tree import SceneTree, find_node, walk
from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

from rotri_exec.exceptions import InvalidInput

log = logging.getLogger(__name__)

ROOT = "meshcat"
_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>{title}</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
{mainminjs}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
        </script>
        <style>
            body {{margin: 0; }}
            #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
        </style>
    </body>
</html>
"""


class OfflineWindow:
    """In-process stand-in for meshcat's ``ViewerWindow``: keeps the server's scene tree.

    It applies each command exactly as ``meshcat.servers.zmqserver`` does (set_object
    replaces the object and clears its properties, delete removes a subtree) and writes
    the same static HTML (``main.min.js`` inlined, one base64 msgpack command per node).
    """

    web_url = None

    def __init__(self):
        self.tree = SceneTree()
        self.controls: dict[str, bytes] = {}  # GUI controls (set_control), replayed last
        self.n_commands = 0

    def send(self, command) -> None:
        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        self.n_commands += 1
        kind = data["type"]
        if kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "set_control":
            self.controls[data["name"]] = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise InvalidInput("command", f"unsupported meshcat command {kind!r}")

    def get_scene(self, title: str = "rotri-exec") -> str:
        commands = []
        for node in walk(self.tree):
            for blob in [node.object, *node.properties, node.transform, node.animation]:
                if blob is not None:
                    commands.append(create_command(blob))
        commands += [create_command(blob) for blob in self.controls.values()]
        mainminjs = (Path(VIEWER_ROOT) / "main.min.js").read_text()
        return _HTML_TEMPLATE.format(title=title, mainminjs=mainminjs, commands="".join(commands))

    def close(self) -> None:
        self.tree = SceneTree()
        self.controls = {}


class SetControl:
    """meshcat's ``set_control`` command: a dat.gui control whose JS callback is evaluated in
    the viewer (the Python server of meshcat 0.3.2 does not forward it; static pages replay it).
    A number ``value`` with ``vmin``/``vmax``/``step`` makes a slider, a bool a checkbox."""

    def __init__(self, name: str, callback: str, value: float | bool, vmin: float | None = None,
                 vmax: float | None = None, step: float | None = None):
        self.data = {"type": "set_control", "name": name, "callback": callback, "value": value, "path": ""}
        # a checkbox has no range: its command carries no min, max or step
        self.data.update({k: v for k, v in (("min", vmin), ("max", vmax), ("step", step)) if v is not None})

    def lower(self) -> dict:
        return self.data


def add_checkbox(vis: meshcat.Visualizer, name: str, callback: str, value: bool = False) -> bool:
    """A checkbox ``name`` on a static page; ``callback`` is a JS function ``(checked) => ...``
    evaluated with ``this`` the meshcat viewer. Returns False (nothing added) on a live server,
    which does not forward GUI controls."""
    if not isinstance(vis.window, OfflineWindow):
        log.info("the meshcat server does not forward GUI controls: %r not added", name)
        return False
    vis.window.send(SetControl(name, callback, bool(value)))
    return True


def add_step_slider(vis: meshcat.Visualizer, times: np.ndarray, value: int = 0, name: str = "step") -> bool:
    """A "step" slider that seeks the animation to sample k (time ``times[k]`` [s] from its start).

    Only static pages (offline viewers) get it; the live server has meshcat's time
    scrubber in the Animations panel. Returns whether the slider was added.
    """
    if not isinstance(vis.window, OfflineWindow):
        log.info("the meshcat server does not forward GUI controls: use the Animations time slider")
        return False
    times = np.asarray(times, float)
    js = ",".join(f"{x:.6g}" for x in times)
    # meshcat's Animator.seek only moves actions that are running: start them (the animator
    # itself stays stopped, so the pose stays at the sought time until "play" is pressed)
    callback = ("(k) => { const t = [" + js + "]; const an = this.animator; "
                "for (const a of an.actions) { a.play(); a.paused = false; } "
                "an.seek(t[Math.max(0, Math.min(t.length - 1, Math.round(k)))]); }")
    vis.window.send(SetControl(name, callback, int(value), 0, len(times) - 1, 1))
    return True


def offline_viewer() -> meshcat.Visualizer:
    """A viewer that records the scene in process (no server)."""
    return meshcat.Visualizer(window=OfflineWindow())


def server_viewer(zmq_url: str | None = None) -> meshcat.Visualizer:
    """Start meshcat's server on localhost (or connect to ``zmq_url``); its URL: ``vis.url()``."""
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
        vis = meshcat.Visualizer(zmq_url=zmq_url)
    log.info("meshcat server at %s", vis.url())
    return vis


def close_viewer(vis: meshcat.Visualizer) -> None:
    """Stop a viewer's server subprocess (if it started one) and close its socket."""
    window = vis.window
    if isinstance(window, OfflineWindow):
        window.close()
        return
    sock = getattr(window, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


def at(vis: meshcat.Visualizer, path: str) -> meshcat.Visualizer:
    """The handle of ``path`` below the viewer's root (a leading '/' is ignored)."""
    return vis[path.lstrip("/")]


def absolute(vis: meshcat.Visualizer, path: str) -> meshcat.Visualizer:
    """A handle outside ``/meshcat`` (``/Cameras/default``, ``/Background``, ``/Grid``)."""
    return meshcat.Visualizer.view_into(vis.window, MeshcatPath(tuple(p for p in path.split("/") if p)))


def export_html(vis: meshcat.Visualizer, path: str | Path) -> Path:
    """Write the self-contained static page of the current scene (opens without a server)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    window = vis.window
    html = window.get_scene() if isinstance(window, OfflineWindow) else vis.static_html()
    path.write_text(html)
    log.info("wrote %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return path


# ---- reading a scene back (tests, audits of an exported page) ------------------------
def _lowered_tree(tree) -> dict[str, dict]:
    out: dict[str, dict] = {}

    def rec(node, prefix):
        entry = {"object": None, "transform": None, "properties": [], "animation": None}
        if node.object is not None:
            entry["object"] = umsgpack.unpackb(node.object)
        if node.transform is not None:
            entry["transform"] = umsgpack.unpackb(node.transform)
        entry["properties"] = [umsgpack.unpackb(p) for p in node.properties]
        if node.animation is not None:
            entry["animation"] = umsgpack.unpackb(node.animation)
        out[prefix or "/"] = entry
        for k, child in node.items():
            rec(child, f"{prefix}/{k}")

    rec(tree, "")
    return out


def scene_nodes(vis: meshcat.Visualizer) -> dict[str, dict]:
    """Every node of an offline viewer's tree: path -> lowered object/transform/properties."""
    if not isinstance(vis.window, OfflineWindow):
        return html_nodes(vis.static_html())
    return _lowered_tree(vis.window.tree)


def scene_paths(vis: meshcat.Visualizer, with_object: bool = True) -> set[str]:
    """Paths below ``/meshcat`` (as ``/robot/...``) that hold an object (or any node)."""
    nodes = scene_nodes(vis)
    prefix = f"/{ROOT}"
    return {p[len(prefix):] for p, n in nodes.items()
            if p.startswith(prefix + "/") and (n["object"] is not None or not with_object)}


_COMMAND = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')


def html_commands(html: str) -> list[dict]:
    """The meshcat commands embedded in a static page, decoded (in order)."""
    return [umsgpack.unpackb(base64.b64decode(m)) for m in _COMMAND.findall(html)]


def html_nodes(html: str) -> dict[str, dict]:
    """Replay a static page's commands into a tree: path -> lowered object/transform/properties."""
    window = OfflineWindow()

    class _Raw:
        def __init__(self, data):
            self.data = data

        def lower(self):
            return self.data

    for cmd in html_commands(html):
        window.send(_Raw(cmd))
    return _lowered_tree(window.tree)


def node_matrix(node: dict) -> np.ndarray | None:
    """The 4x4 transform of a lowered node (None if it has none)."""
    if node["transform"] is None:
        return None
    return np.array(node["transform"]["matrix"], float).reshape(4, 4).T
