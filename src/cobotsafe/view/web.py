"""The 3-D web view (viser, behind this adapter): robot, capsules, labelled cloud, limiting pair, delta.

    import cobotsafe as cs
    from cobotsafe.view import WebView

    robot = cs.robots.load("baxter")
    view = WebView(robot)                     # http://127.0.0.1:8080 (port=0: a free port)
    print(view.url)
    a, b = robot.positions(q)
    view.update(q=q, segments_a=a, segments_b=b, radius=robot.radius, points=P, labels=labels,
                regions=names, point_delta=res.point_delta, delta=res.delta,
                limiting=res.limiting if res.limited else None, t=t)
    view.show_output(monitor_output, q, P, labels)   # the same from a cobotsafe.monitor.MonitorOutput

What is drawn (docs/view.md): the robot's URDF meshes at q; every capsule (translucent amber; the
limiting one red); the human cloud coloured by body region (cobotsafe.view.palette) or by per-point
delta (RdYlGn, GUI toggle); the limiting pair as a red line from the robot's axis point at s on
segment k to the human point, with a marker at each end and the distance; a delta gauge (number
and coloured bar), the status line and a delta / distance time series (uPlot).

The server listens on 127.0.0.1 unless told otherwise: the view shows a person's position, and
has no authentication.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..regions import region_names
from . import palette
from .follow import MonitorFollower
from .frame import ViewFrame, axis_point
from .urdf import RobotMeshes

COLOURINGS = ("region", "delta")            # cloud colour modes: by body region, by per-point delta
_COLOURING_LABELS = {"region": "body region", "delta": "per-point δ"}
CAPSULE_OPACITY = 0.35                      # [-] capsules are translucent so the meshes show through
CELL_COLOR = (150, 150, 160)                # the cell's rigid shapes ([geometry]: tables, walls, fixtures)
CELL_OPACITY = 0.3                          # [-] translucent: the person behind a table stays visible
PLANE_SIZE = 4.0                            # [m] side of the square drawn for an (unbounded) plane
DEFAULT_CAMERA = ((1.1, -2.9, 1.3), (0.7, 0.0, 0.1))   # [m] (position, look-at) in the robot base frame


def _shortest_arc(u: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) rotating +z onto the unit vector u (the capsule mesh's axis onto a->b)."""
    w = 1.0 + u[2]
    if w < 1e-12:                           # u = -z: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    quat = np.array([w, -u[1], u[0], 0.0])  # (1 + z.u, z x u)
    return quat / np.linalg.norm(quat)


class WebView:
    """A viser server showing one robot and the person near it, updated frame by frame.

    robot: cobotsafe.Robot (its URDF meshes are drawn; q follows its joint order).
    host, port: where to listen (port 0: a free port; viser moves to the next free port when the one asked
    for is taken, `url` tells the one bound). meshes: "visual" (the URDF's visual meshes), "collision" (its
    collision geometry, lighter) or None (capsules only).
    robot_color: (r, g, b) for every mesh, None for the URDF's own materials. region_colors: name -> (r, g, b)
    additions to the palette. colouring: "region" or "delta". history [s]: span of the time series.
    max_points: most cloud points sent to the browser per frame (an evenly strided subset beyond; the GUI
    tells how many are shown). point_size [m]. camera: ((x, y, z) position, (x, y, z) look-at) [m].
    """

    def __init__(self, robot, host: str = "127.0.0.1", port: int = 8080, *, meshes: Optional[str] = "visual",
                 robot_color: Optional[Tuple[int, int, int]] = palette.ROBOT_COLOR,
                 region_colors: Optional[Mapping[str, Tuple[int, int, int]]] = None, colouring: str = "region",
                 history: float = 30.0, max_points: int = 100_000, point_size: float = 0.012,
                 camera: Tuple[Sequence[float], Sequence[float]] = DEFAULT_CAMERA, title: str = "cobotsafe",
                 package_dirs: Optional[Sequence[str]] = None, verbose: bool = False):
        import viser  # optional extra [view]

        if colouring not in COLOURINGS:
            raise ValueError(f"colouring = {colouring!r}: expected one of {', '.join(map(repr, COLOURINGS))}")
        if not (isinstance(history, (int, float)) and math.isfinite(history) and history > 0):
            raise ValueError(f"history = {history!r}: expected a time span > 0 [s]")
        if isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 1:
            raise ValueError(f"max_points = {max_points!r}: expected an integer >= 1")
        if not (isinstance(point_size, (int, float)) and math.isfinite(point_size) and point_size > 0):
            raise ValueError(f"point_size = {point_size!r}: expected a size > 0 [m]")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port = {port!r}: expected an integer in [0, 65535] (0: a free port)")
        self.robot = robot
        self.regions: Optional[Tuple[str, ...]] = None   # default region names of show_output (None: the 12)
        self._nq, self._L = int(robot.nq), len(robot)
        self._region_overrides = dict(region_colors or {})
        self._history = float(history)
        self._max_points = max_points
        self._lock = threading.RLock()
        self._frame: Optional[ViewFrame] = None
        self._series: deque = deque()            # (t [s], delta [-], distance [m])
        self._capsule_shape = np.full((self._L, 2), np.nan)   # (length, radius) [m] of each capsule mesh
        self._limiting_segment = -1
        self._shown = np.zeros(0, dtype=np.intp)  # indices of the cloud points sent to the browser
        self.frames = 0                          # frames drawn
        self.series_resets = 0                   # times the time series restarted (t went back)

        self.meshes = RobotMeshes(robot, package_dirs, meshes) if meshes is not None else None
        self.server = viser.ViserServer(host=host, port=port, label=title, verbose=verbose)
        try:
            self._build_scene(camera, robot_color, point_size)
            self._build_gui(colouring, point_size)
        except Exception:
            self.server.stop()
            raise

    # -- construction ------------------------------------------------------------------------
    def _build_scene(self, camera, robot_color, point_size: float) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        position, look_at = camera
        self.server.initial_camera.position = tuple(float(x) for x in position)
        self.server.initial_camera.look_at = tuple(float(x) for x in look_at)
        self._robot_root = scene.add_frame("/robot", show_axes=False)
        self._urdf = None
        if self.meshes is not None:
            from viser.extras import ViserUrdf  # optional extra [view]

            color = None if robot_color is None else tuple(int(c) for c in robot_color)
            visual = self.meshes.kind == "visual"
            self._urdf = ViserUrdf(self.server, self.meshes.urdf, root_node_name="/robot", load_meshes=visual,
                                   load_collision_meshes=not visual, mesh_color_override=color,
                                   collision_mesh_color_override=color)
        self._capsule_root = scene.add_frame("/capsules", show_axes=False)
        self._capsules: List = [None] * self._L
        self._cloud = scene.add_point_cloud("/cloud", np.zeros((0, 3), dtype=np.float32), palette.NO_DELTA_COLOR,
                                            point_size=point_size, point_shape="circle", precision="float32",
                                            point_shading="flat")
        self._limit_root = scene.add_frame("/limiting", show_axes=False, visible=False)
        zero = np.zeros((1, 2, 3), dtype=np.float32)
        self._limit_line = scene.add_line_segments("/limiting/line", zero, palette.LIMITING_COLOR, thickness=0.008)
        self._limit_robot = scene.add_icosphere("/limiting/robot_point", radius=0.02, color=palette.LIMITING_COLOR,
                                                subdivisions=2)
        self._limit_human = scene.add_icosphere("/limiting/human_point", radius=0.02, color=palette.LIMITING_COLOR,
                                                subdivisions=2)
        self._limit_label = scene.add_label("/limiting/label", "")

    def _build_gui(self, colouring: str, point_size: float) -> None:
        from viser import uplot  # optional extra [view]

        gui = self.server.gui
        with gui.add_folder("Safety"):
            self._status = gui.add_markdown("waiting for the first frame")
            self._delta_number = gui.add_number("δ", 0.0, min=0.0, max=1.0, step=0.001, disabled=True,
                                                hint="largest safe speed scaling [-], 0 = protective stop")
            self._delta_bar = gui.add_progress_bar(0.0, color=palette.delta_color(0.0))
            self._distance_number = gui.add_number("distance [m]", 0.0, step=0.001, disabled=True,
                                                   hint="distance of the limiting pair (or the given one) [m]")
            self._plot = gui.add_uplot(
                data=(np.zeros(0), np.zeros(0), np.zeros(0)),
                series=(uplot.Series(label="t [s]"),
                        uplot.Series(label="δ", stroke="#d95f02", width=2, scale="delta"),
                        uplot.Series(label="distance [m]", stroke="#2166ac", width=1.5, scale="m")),
                scales={"x": uplot.Scale(time=False), "delta": uplot.Scale(auto=False, range=(0.0, 1.05)),
                        "m": uplot.Scale(auto=True)},
                axes=(uplot.Axis(label="t [s]"), uplot.Axis(scale="delta", label="δ"),
                      uplot.Axis(scale="m", side=1, label="m")),
                title="δ and distance", aspect=1.6)
        with gui.add_folder("Display"):
            self._colouring = gui.add_dropdown("cloud colour", tuple(_COLOURING_LABELS.values()),
                                               initial_value=_COLOURING_LABELS[colouring])
            self._show_robot = gui.add_checkbox("robot meshes", self.meshes is not None,
                                                disabled=self.meshes is None)
            self._show_capsules = gui.add_checkbox("capsules", True)
            self._show_cloud = gui.add_checkbox("human cloud", True)
            self._show_limiting = gui.add_checkbox("limiting pair", True)
            self._point_size = gui.add_slider("point size [m]", min=0.002, max=0.05, step=0.001,
                                              initial_value=float(point_size))
            self._cloud_info = gui.add_markdown("cloud: no points")
            self._legend = gui.add_html(palette.legend_html(region_names(), self._region_overrides))

        @self._colouring.on_update
        def _(_event) -> None:
            with self._lock:
                self._recolour()

        @self._show_robot.on_update
        def _(_event) -> None:
            self._robot_root.visible = bool(self._show_robot.value)

        @self._show_capsules.on_update
        def _(_event) -> None:
            self._capsule_root.visible = bool(self._show_capsules.value)

        @self._show_cloud.on_update
        def _(_event) -> None:
            self._cloud.visible = bool(self._show_cloud.value)

        @self._show_limiting.on_update
        def _(_event) -> None:
            with self._lock:
                self._draw_limiting()

        @self._point_size.on_update
        def _(_event) -> None:
            self._cloud.point_size = float(self._point_size.value)

    @classmethod
    def for_monitor(cls, monitor, **kwargs) -> "WebView":
        """A view of a cobotsafe.monitor.Monitor's robot, on the cell's [view] host and port, whose show_output
        reads labels as codes into the cell's region names (inputs.regions)."""
        cfg = monitor.config
        kwargs.setdefault("host", cfg.view.host)
        kwargs.setdefault("port", cfg.view.port)
        kwargs.setdefault("title", f"cobotsafe monitor: {cfg.name}")
        view = cls(monitor.robot, **kwargs)
        view.regions = tuple(cfg.regions)
        if cfg.geometry is not None:
            view.show_geometry(cfg.geometry.shapes)
        return view

    def show_geometry(self, geometry) -> List:
        """Draw the cell's rigid shapes (cobotsafe.cell_geometry.CellGeometry, robot base frame) under /cell: boxes
        and meshes as they are, a plane as a PLANE_SIZE square about its point. Returns the scene handles."""
        from scipy.spatial.transform import Rotation
        scene, handles = self.server.scene, []
        for shape in geometry.shapes:
            name = f"/cell/{shape.name}"
            if shape.kind == "box":
                x, y, z, w = Rotation.from_matrix(shape.rotation).as_quat()
                handles.append(scene.add_box(name, CELL_COLOR, tuple(shape.size), opacity=CELL_OPACITY,
                                             wxyz=(w, x, y, z), position=tuple(shape.center)))
            elif shape.kind == "plane":
                # a thin slab whose top face is the plane (the rigid side is behind it)
                thick = 0.005
                handles.append(scene.add_box(name, CELL_COLOR, (PLANE_SIZE, PLANE_SIZE, thick), opacity=CELL_OPACITY,
                                             wxyz=tuple(_shortest_arc(shape.normal)),
                                             position=tuple(shape.point - 0.5 * thick * shape.normal)))
            else:
                handles.append(scene.add_mesh_simple(name, shape.vertices.astype(np.float32),
                                                     shape.triangles.astype(np.uint32), color=CELL_COLOR,
                                                     opacity=CELL_OPACITY, side="double"))
        self.geometry_handles = handles
        return handles

    def follow(self, monitor, **kwargs):
        """A callback drawing `monitor`'s outputs here (cobotsafe.view.follow.MonitorFollower; keyword arguments
        max_rate [Hz], pace): LiveMonitor(..., on_output=view.follow(mon)), or
        replay(bag, cfg, monitor=cobotsafe.view.watch(mon, view.follow(mon)))."""
        return MonitorFollower(self, monitor, **kwargs)

    # -- public API --------------------------------------------------------------------------
    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    @property
    def colouring(self) -> str:
        """The cloud's colour mode, "region" or "delta" (the GUI's dropdown)."""
        label = self._colouring.value
        return next(k for k, v in _COLOURING_LABELS.items() if v == label)

    @colouring.setter
    def colouring(self, mode: str) -> None:
        if mode not in COLOURINGS:
            raise ValueError(f"colouring = {mode!r}: expected one of {', '.join(map(repr, COLOURINGS))}")
        with self._lock:
            self._colouring.value = _COLOURING_LABELS[mode]   # viser runs its on_update callback: recolours

    @property
    def frame(self) -> Optional[ViewFrame]:
        """The frame on screen (checked inputs), None before the first update."""
        return self._frame

    def series(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t [s], delta [-], distance [m]) of the time series on screen."""
        with self._lock:
            if not self._series:
                return np.zeros(0), np.zeros(0), np.zeros(0)
            arr = np.array(self._series, dtype=np.float64)
            return arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy()

    def update(self, *, q, segments_a=None, segments_b=None, radius=None, points, labels,
               regions: Optional[Sequence[str]] = None, point_delta=None, delta: float,
               limiting: Optional[Mapping] = None, t: float, distance: Optional[float] = None,
               status: str = "") -> ViewFrame:
        """Draw one frame (SI units, robot base frame); returns the checked frame.

        q (nq,) [rad|m] in the robot's joint order; segments_a, segments_b (L, 3) [m] and radius (L,) [m]:
        the capsules (default: robot.positions(q) and robot.radius); points (N, 3) [m], labels (N,) int
        codes into `regions` (default: the 12 ISO/TS 15066 names, cobotsafe.region_names()); point_delta
        (N,) [-] or None; delta [-] in [0, 1]; limiting: dict(segment, point, s, distance [m]) or None;
        t [s] (a t earlier than the last one restarts the time series); distance [m] to plot (default: the
        limiting pair's); status: why delta is 0 when the safety function stopped ("" when fine).
        Raises ValueError naming the first bad quantity; nothing is drawn then.
        """
        if segments_a is None or segments_b is None:
            if segments_a is not None or segments_b is not None:
                raise ValueError("segments_a and segments_b: give both (or neither, for robot.positions(q))")
            segments_a, segments_b = self.robot.positions(q)
        frame = ViewFrame.build(q=q, segments_a=segments_a, segments_b=segments_b,
                                radius=self.robot.radius if radius is None else radius, points=points,
                                labels=labels, regions=regions, point_delta=point_delta, delta=delta,
                                limiting=limiting, t=t, distance=distance, status=status, nq=self._nq,
                                segments=self._L)
        palette.region_colors(frame.regions, self._region_overrides)   # every region has a colour, else raise
        self._draw(frame)
        return frame

    def show_output(self, output, q=None, points=None, labels=None,
                    regions: Optional[Sequence[str]] = None) -> ViewFrame:
        """Draw a cobotsafe.monitor.MonitorOutput with the cloud (points, labels) it was computed from.

        q: the joint state [rad] (default: output.q, the one the monitor used); regions: the cell's region
        names, mon.config.regions (default: those of for_monitor's cell, else the standard 12). The capsules
        come from robot.positions(q).
        The emitted delta is shown; when the monitor stopped the robot (ok False) the status says why; the
        limiting pair is drawn when the output has one (segment >= 0), labelled with its distance to the
        capsule itself (surface_distance)."""
        if q is None:
            q = getattr(output, "q", None)
            if q is None:
                raise ValueError("q is missing: expected the joint state the output was computed from "
                                 "(output.q is None)")
        if points is None or labels is None:
            raise ValueError("points and labels are missing: expected the cloud the output was computed from")
        a, b = self.robot.positions(q)
        frame = ViewFrame.from_output(output, q=q, points=points, labels=labels, segments_a=a, segments_b=b,
                                      radius=self.robot.radius, regions=self.regions if regions is None else regions,
                                      nq=self._nq, segments=self._L)
        palette.region_colors(frame.regions, self._region_overrides)
        self._draw(frame)
        return frame

    def close(self) -> None:
        self.server.stop()

    def __enter__(self) -> "WebView":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- drawing -----------------------------------------------------------------------------
    def _draw(self, frame: ViewFrame) -> None:
        with self._lock, self.server.atomic():
            previous = self._frame
            self._frame = frame
            if self._urdf is not None:
                self._urdf.update_cfg(self.meshes.configuration(frame.q))
            self._draw_capsules(frame)
            n = len(frame.points)
            if n > self._max_points:
                self._shown = np.unique(np.linspace(0, n - 1, self._max_points).round().astype(np.intp))
            else:
                self._shown = np.arange(n)
            self._cloud.points = frame.points[self._shown].astype(np.float32)
            self._recolour()
            if previous is None or previous.regions != frame.regions:
                self._legend_regions = frame.regions
                self._update_legend()
            self._draw_limiting()
            self._draw_gauge(frame)
            self._append_series(frame)
            self.frames += 1

    def _draw_capsules(self, frame: ViewFrame) -> None:
        import trimesh  # optional extra [view]

        scene = self.server.scene
        limit = frame.limiting.segment if frame.limiting is not None else -1
        for k in range(self._L):
            a, b, r = frame.a[k], frame.b[k], float(frame.radius[k])
            axis = b - a
            length = float(np.linalg.norm(axis))
            shape = np.array([length, r])
            if self._capsules[k] is None or not np.allclose(shape, self._capsule_shape[k], rtol=0, atol=1e-9):
                # a new mesh only when the capsule's shape changes (never, for a rigid robot): poses otherwise
                mesh = trimesh.creation.capsule(height=length, radius=r, count=[16, 16])
                color = palette.LIMITING_COLOR if k == limit else palette.CAPSULE_COLOR
                self._capsules[k] = scene.add_mesh_simple(
                    f"/capsules/{k}", mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32), color=color,
                    opacity=CAPSULE_OPACITY, cast_shadow=False, receive_shadow=False)
                self._capsule_shape[k] = shape
            handle = self._capsules[k]
            handle.position = tuple((0.5 * (a + b)).tolist())
            handle.wxyz = tuple(_shortest_arc(axis / length if length > 0 else np.array([0.0, 0.0, 1.0])).tolist())
        if limit != self._limiting_segment:
            if 0 <= self._limiting_segment < self._L:
                self._capsules[self._limiting_segment].color = palette.CAPSULE_COLOR
            if limit >= 0:
                self._capsules[limit].color = palette.LIMITING_COLOR
            self._limiting_segment = limit

    def _cloud_colors(self, frame: ViewFrame) -> np.ndarray:
        """(n, 3) uint8 colours of the points shown, for the current colouring."""
        shown = self._shown
        if self.colouring == "delta":
            if frame.point_delta is None:
                return np.tile(np.array(palette.NO_DELTA_COLOR, dtype=np.uint8), (len(shown), 1))
            return palette.delta_colors(frame.point_delta[shown])
        table = palette.region_colors(frame.regions, self._region_overrides)
        return table[frame.labels[shown]]

    def _recolour(self) -> None:
        frame = self._frame
        if frame is None:
            self._update_legend()
            return
        self._cloud.colors = self._cloud_colors(frame)
        self._update_legend()
        n, shown = len(frame.points), len(self._shown)
        info = f"cloud: {n} points" + ("" if shown == n else f", {shown} shown (every {n / shown:.1f}th)")
        if self.colouring == "delta" and frame.point_delta is None:
            info += " — no per-point δ in this frame: shown grey"
        self._cloud_info.content = info

    def _update_legend(self) -> None:
        regions = getattr(self, "_legend_regions", region_names())
        self._legend.content = (palette.delta_legend_html() if self.colouring == "delta"
                                else palette.legend_html(regions, self._region_overrides))

    def _draw_limiting(self) -> None:
        frame = self._frame
        lim = frame.limiting if frame is not None else None
        if lim is None or not self._show_limiting.value:
            self._limit_root.visible = False
            return
        robot_point = axis_point(lim, frame.a, frame.b)
        human_point = frame.points[lim.point]
        self._limit_line.points = np.array([[robot_point, human_point]], dtype=np.float32)
        self._limit_robot.position = tuple(robot_point.tolist())
        self._limit_human.position = tuple(human_point.tolist())
        self._limit_label.position = tuple((0.5 * (robot_point + human_point)).tolist())
        self._limit_label.text = f"{lim.distance:.3f} m"
        self._limit_root.visible = True

    def _draw_gauge(self, frame: ViewFrame) -> None:
        self._delta_number.value = round(frame.delta, 3)
        self._delta_bar.value = 100.0 * frame.delta
        self._delta_bar.color = palette.delta_color(frame.delta)
        self._distance_number.value = round(frame.distance, 3) if math.isfinite(frame.distance) else 0.0
        names = self.robot.segment_names
        text = f"**δ = {frame.delta:.3f}** at t = {frame.t:.2f} s"
        if frame.status:
            text += f"  \n**protective stop**: {frame.status}"
        lim = frame.limiting
        if lim is not None:
            region = frame.regions[frame.labels[lim.point]]
            text += (f"  \nlimited by `{names[lim.segment]}` (s = {lim.s:.2f}) and a `{region}` point "
                     f"(#{lim.point}) at {lim.distance:.3f} m")
        elif not frame.status:
            text += "  \nnothing limits: full speed" if frame.delta == 1.0 else "  \nno limiting pair given"
        self._status.content = text

    def _append_series(self, frame: ViewFrame) -> None:
        if self._series and frame.t < self._series[-1][0]:
            self._series.clear()          # time went back: a replay restarted
            self.series_resets += 1
        self._series.append((frame.t, frame.delta, frame.distance))
        while self._series and self._series[0][0] < frame.t - self._history:
            self._series.popleft()
        arr = np.array(self._series, dtype=np.float64)
        self._plot.data = (arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy())

    # -- inspection (tests, docs) ------------------------------------------------------------
    def node_names(self) -> Dict[str, str]:
        """{scene node name: handle type} of every node the view created that the server holds."""
        out = {}
        for name, handle in self.server.scene._handle_from_node_name.items():
            out[name] = type(handle).__name__
        return out
