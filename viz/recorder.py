"""The recorder: a run's track, trace and scenario → a Rerun recording.

Everything is buffered in numpy during the run and sent afterwards with ``send_columns``
(one call per entity), so recording never slows the physics loop. Entity layout
(docs/design.md): ``world/track/{road,verge,markings,centreline,start_line}``, ``world/car``
(per-tick pose) with ``body`` and four ``wheel_*`` (front wheels steer), ``world/car_path``,
``emrac/states/<name>`` (reference model red, vehicle blue, error orange),
``emrac/gains/...``, ``emrac/switching``, ``steering``, ``curvature``, ``speed``,
``tracking/cross_track_error``. Several runs go under ``cases/<name>/`` of one recording so
that they overlay in the comparison panels.
"""

from __future__ import annotations

import hashlib
import math
import re
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import tracks

RED, BLUE, ORANGE = (214, 39, 40), (31, 119, 180), (255, 127, 14)
GREEN, GREY, PURPLE = (44, 160, 44), (127, 127, 127), (148, 103, 189)
WHEELS = ("fl", "fr", "rl", "rr")
WHEEL_COLOURS = [RED, ORANGE, BLUE, GREEN]
# (entity, trace column, series label, scale): the plugin tyres' recorded fields
TYRE_SERIES = (("load", "tyre_fz", "normal load Fz (kN)", 1e-3),
               ("lateral_force", "tyre_fy", "lateral force Fy (kN)", 1e-3),
               ("longitudinal_force", "tyre_fx", "longitudinal force Fx (kN)", 1e-3),
               ("slip_angle", "tyre_alpha", "slip angle α (deg)", 180.0 / math.pi),
               ("slip_ratio", "tyre_kappa", "slip ratio κ", 1.0))
STATES = (("vy", "lateral velocity vy (m/s)"), ("rz", "yaw rate rz (rad/s)"),
          ("eta_e", "lateral error ηe (m)"), ("dpsi", "heading error Δψ (rad)"),
          ("delta", "actuator state δa (rad)"))
CASE_COLOURS = [BLUE, RED, GREEN, ORANGE, PURPLE, GREY]


@dataclass
class RunView:
    """What the recorder needs of a run: its name, track, trace columns (dict of arrays),
    the car's geometry (the wheel centres' height in the car's frame, whose origin is
    the CG)."""

    name: str
    track: tracks.Centreline
    columns: dict[str, np.ndarray]
    wheelbase: float
    track_width: float
    lf: float
    lr: float
    wheel_radius: float
    wheel_centre_z: float
    controller: str = "emrac"


def entity_name(text: str) -> str:
    """A name as one entity path part (letters, digits, ``_``, ``-`` and ``.``)."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text) or "_"


def controller_columns(columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A controller's own record columns (``ctrl_<name>``), unless they are EMRAC's, which
    go to their own entities."""
    if "ctrl_x" in columns and "ctrl_xm" in columns:
        return {}
    return {k[5:]: v for k, v in columns.items() if k.startswith("ctrl_")}


def quaternion_xyzw(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Z-Y-X (yaw, pitch, roll) Euler angles → quaternions in Rerun's x, y, z, w order
    (MuJoCo stores w, x, y, z: this is the one place that converts)."""
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.stack([x, y, z, w], axis=1)


def _ackermann(steer: np.ndarray, wheelbase: float, track_width: float):
    t = np.tan(steer)
    half = 0.5 * track_width
    return (np.arctan(wheelbase * t / (wheelbase - half * t)),
            np.arctan(wheelbase * t / (wheelbase + half * t)))


class _Writer:
    def __init__(self, rec: rr.RecordingStream):
        self.rec = rec

    def series(self, path: str, ticks: np.ndarray, times: np.ndarray, values: np.ndarray,
               names: list[str], colours: list[tuple[int, int, int]]) -> None:
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = values[:, None]
        self.rec.log(path, rr.SeriesLines(colors=colours, names=names, widths=1.5),
                     static=True)
        self.rec.send_columns(path, indexes=[rr.TimeColumn("tick", sequence=ticks),
                                             rr.TimeColumn("sim_time", duration=times)],
                              columns=rr.Scalars.columns(scalars=values))


def _log_track(rec: rr.RecordingStream, base: str, track: tracks.Centreline) -> None:
    mesh = tracks.road_mesh(track)
    for part, path in ((mesh.road, "road"), (mesh.verge, "verge"),
                       (mesh.markings, "markings")):
        rec.log(f"{base}world/track/{path}", rr.Mesh3D(
            vertex_positions=part.vertices, triangle_indices=part.faces,
            vertex_normals=part.normals, vertex_colors=part.colors), static=True)
    pts = np.stack([track.x, track.y, np.full(track.size, 0.02)], axis=1)
    if track.closed:
        pts = np.vstack([pts, pts[:1]])
    rec.log(f"{base}world/track/centreline",
            rr.LineStrips3D([pts], colors=[(255, 220, 0)], radii=0.05), static=True)
    nx, ny = -math.sin(track.heading[0]), math.cos(track.heading[0])
    wl, wr = track.width_left[0], track.width_right[0]
    start = [[track.x[0] - wr * nx, track.y[0] - wr * ny, 0.03],
             [track.x[0] + wl * nx, track.y[0] + wl * ny, 0.03]]
    rec.log(f"{base}world/track/start_line",
            rr.LineStrips3D([start], colors=[(255, 255, 255)], radii=0.2), static=True)


def _log_run(rec: rr.RecordingStream, run: RunView, base: str,
             case_colour: tuple[int, int, int] | None = None) -> None:
    """One run's entities under ``base``. With ``case_colour`` (several runs in one
    recording) the series that the comparison tab overlays carry the run's name and
    colour, so the cases can be told apart."""
    c = run.columns
    n = len(c["time"])
    ticks = np.arange(n, dtype=np.int64)
    t = np.asarray(c["time"], dtype=np.float64)
    w = _Writer(rec)
    idx = [rr.TimeColumn("tick", sequence=ticks), rr.TimeColumn("sim_time", duration=t)]
    # The car: pose per tick, body and wheels below it in its frame.
    translation = np.stack([c["x"], c["y"], c["z"]], axis=1)
    quat = quaternion_xyzw(c["yaw"], c["pitch"], c["roll"])
    rec.send_columns(f"{base}world/car", indexes=idx,
                     columns=rr.Transform3D.columns(translation=translation, quaternion=quat))
    rec.log(f"{base}world/car/body", rr.Boxes3D(
        centers=[[-0.2, 0.0, 0.1], [-0.4, 0.0, 0.6]], half_sizes=[[2.3, 0.9, 0.3],
                                                                 [1.2, 0.8, 0.22]],
        colors=[(190, 30, 30), (60, 70, 80)], fill_mode="solid"), static=True)
    left, right = _ackermann(c["steer_applied"], run.wheelbase, run.track_width)
    half = 0.5 * run.track_width
    zero = np.zeros(n)
    for name, pos, angle in (("wheel_fl", (run.lf, half), left),
                             ("wheel_fr", (run.lf, -half), right),
                             ("wheel_rl", (-run.lr, half), zero),
                             ("wheel_rr", (-run.lr, -half), zero)):
        path = f"{base}world/car/{name}"
        rec.log(path, rr.Transform3D(translation=[pos[0], pos[1], run.wheel_centre_z]),
                static=True)
        rec.log(f"{path}/tyre", rr.Cylinders3D(lengths=[0.2], radii=[run.wheel_radius],
                                               rotation_axis_angles=[rr.RotationAxisAngle(
                                                   axis=[1, 0, 0], angle=math.pi / 2)],
                                               colors=[(20, 20, 20)], fill_mode="solid"),
                static=True)
        steer_quat = quaternion_xyzw(angle, zero, zero)
        rec.send_columns(path, indexes=idx,
                         columns=rr.Transform3D.columns(quaternion=steer_quat))
    path_pts = np.stack([c["x"], c["y"], np.full(n, 0.05)], axis=1)
    rec.log(f"{base}world/car_path", rr.LineStrips3D([path_pts], colors=[BLUE], radii=0.08),
            static=True)
    # EMRAC states against the reference model.
    if "ctrl_x" in c:
        x, xm = c["ctrl_x"], c["ctrl_xm"]
        for i, (key, label) in enumerate(STATES[: x.shape[1]]):
            w.series(f"{base}emrac/states/{key}", ticks, t,
                     np.stack([xm[:, i], x[:, i], xm[:, i] - x[:, i]], axis=1),
                     [f"{label}: reference model", f"{label}: vehicle", f"{label}: error"],
                     [RED, BLUE, ORANGE])
        k = c["ctrl_K"]
        w.series(f"{base}emrac/gains/state", ticks, t, k,
                 [f"K[{key}]" for key, _ in STATES[: k.shape[1]]],
                 [RED, BLUE, GREEN, ORANGE, PURPLE][: k.shape[1]])
        w.series(f"{base}emrac/gains/reference", ticks, t, c["ctrl_KR"], ["KR (rad·m)"], [BLUE])
        w.series(f"{base}emrac/gains/switching", ticks, t, c["ctrl_KN"], ["KN (rad)"], [PURPLE])
        w.series(f"{base}emrac/switching", ticks, t, np.abs(c["ctrl_phi"]), ["‖φN‖ (rad)"],
                 [PURPLE])
    # Any other controller's own signals, one entity each.
    for signal, values in controller_columns(c).items():
        values = np.asarray(values, dtype=np.float64).reshape(n, -1)
        names = [signal] if values.shape[1] == 1 else \
            [f"{signal}[{i}]" for i in range(values.shape[1])]
        w.series(f"{base}controller/{entity_name(run.controller)}/{entity_name(signal)}",
                 ticks, t, values, names,
                 [CASE_COLOURS[i % len(CASE_COLOURS)] for i in range(values.shape[1])])
    tag = f" ({run.name})" if case_colour else ""
    faded = tuple(int(0.55 * v + 0.45 * 255) for v in case_colour) if case_colour else None
    w.series(f"{base}steering", ticks, t, np.stack([c["steer_cmd"], c["steer_applied"]], 1),
             [f"δf commanded (rad){tag}", f"δf applied (rad){tag}"],
             [faded, case_colour] if case_colour else [ORANGE, BLUE])
    w.series(f"{base}curvature", ticks, t,
             np.stack([c["kappa_des"], c["kappa_ref"], c["kappa_driven"]], 1),
             ["κdes (1/m)", "κref (1/m)", "κ driven, rz/vx (1/m)"], [GREY, RED, BLUE])
    w.series(f"{base}speed", ticks, t, np.stack([c["speed_des"], c["vx"]], 1),
             ["desired speed (m/s)", "speed vx (m/s)"], [GREY, BLUE])
    w.series(f"{base}tracking/cross_track_error", ticks, t, c["cross_track_error"],
             [f"ηxt (m){tag}"], [case_colour or BLUE])
    # The plugin tyres, per wheel.
    if "tyre_fz" in c:
        for key, column, label, scale in TYRE_SERIES:
            w.series(f"{base}vehicle/tyres/{key}", ticks, t, scale * c[column],
                     [f"{label} {wheel}" for wheel in WHEELS], WHEEL_COLOURS)


# Time series show the whole run on load: all of its data (both timelines) on an x axis
# spanning it (the viewer's default axis is a window of ±30 s around the cursor).
WHOLE_RUN = [rrb.VisibleTimeRange(timeline, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.infinite())
             for timeline in ("sim_time", "tick")]
WHOLE_AXIS = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                   end=rrb.TimeRangeBoundary.infinite()))


def _overview_eye(track: tracks.Centreline) -> rrb.EyeControls3D:
    """A camera above the whole track, looking down at its middle from the south."""
    x0, x1, y0, y1 = track.bounds
    cx, cy, extent = 0.5 * (x0 + x1), 0.5 * (y0 + y1), max(x1 - x0, y1 - y0)
    return rrb.EyeControls3D(position=[cx, cy - 0.5 * extent, 1.4 * extent],
                             look_target=[cx, cy, 0.0], eye_up=[0.0, 0.0, 1.0])


def blueprint(bases: list[str], track: tracks.Centreline | None = None,
              tyres: bool = False, controller: str | None = None) -> rrb.Blueprint:
    """The thesis-like layout: the 3D view beside tabs of states vs reference model
    (fig. 5.6), path and curvature (5.7), steering and ‖φN‖ (5.8), cross-track error (5.9),
    the adaptive gains, (plugin tyres) each wheel's load, forces and slips, and (a
    controller other than EMRAC that records signals, named by ``controller``) its own
    signals; several runs get a comparison tab with every case overlaid."""
    b = bases[0]

    legend = rrb.PlotLegend(corner="LeftTop")

    def ts(origin: str, name: str, contents: list[str] | None = None) -> rrb.TimeSeriesView:
        extra = {} if contents is None else {"contents": contents}
        return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend,
                                  time_ranges=WHOLE_RUN, axis_x=WHOLE_AXIS, **extra)

    states = rrb.Grid(*[ts(f"/{b}emrac/states/{k}", label) for k, label in STATES],
                      name="States vs reference model")
    tabs = [
        states,
        rrb.Vertical(rrb.Spatial3DView(origin=f"/{b}world", name="Path"),
                     ts(f"/{b}curvature", "Curvature"), name="Path and curvature"),
        rrb.Vertical(ts(f"/{b}steering", "Steering δf"),
                     ts(f"/{b}emrac/switching", "‖φN‖"), name="Steering and ‖φN‖"),
        rrb.Vertical(ts(f"/{b}tracking/cross_track_error", "Cross-track error ηxt"),
                     ts(f"/{b}speed", "Speed"), name="Cross-track error"),
        rrb.Grid(ts(f"/{b}emrac/gains/state", "State gains K"),
                 ts(f"/{b}emrac/gains/reference", "Reference gain KR"),
                 ts(f"/{b}emrac/gains/switching", "Switching gain KN"), name="Adaptive gains"),
    ]
    if tyres:
        tabs.append(rrb.Grid(*[ts(f"/{b}vehicle/tyres/{key}", label.capitalize())
                               for key, _, label, _ in TYRE_SERIES], name="Tyres"))
    if controller is not None:
        tabs.append(ts(f"/{b}controller/{entity_name(controller)}",
                       f"Controller: {controller}"))
    if len(bases) > 1:
        tabs.insert(0, rrb.Vertical(
            ts("/cases", "Cross-track error, all cases",
               [f"/{p}tracking/cross_track_error" for p in bases]),
            ts("/cases", "Steering δf, all cases", [f"/{p}steering" for p in bases]),
            name="Compare cases"))
    world = f"/{b}world" if len(bases) == 1 else "/"
    overview = rrb.Spatial3DView(origin=world, name="Track",
                                 eye_controls=_overview_eye(track) if track else None)
    chase = rrb.Spatial3DView(origin=world, name="Car (follows the car)",
                              eye_controls=rrb.EyeControls3D(
                                  tracking_entity=f"/{b}world/car", position=[-25, -15, 14],
                                  look_target=[0.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0]))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(overview, chase), rrb.Tabs(*tabs), column_shares=[2, 3]),
        rrb.TimePanel(timeline="sim_time", state="collapsed"), collapse_panels=True)


VIEWER_HOST, VIEWER_PORT = "127.0.0.1", 9876  # the viewer's default gRPC address


def viewer_listening(timeout: float = 0.5) -> bool:
    """Whether a Rerun viewer accepts connections on the default local address (a stream
    to a missing viewer would otherwise wait for it)."""
    import socket

    try:
        with socket.create_connection((VIEWER_HOST, VIEWER_PORT), timeout=timeout):
            return True
    except OSError:
        return False


def record_runs(runs: list[RunView], path: Path | None = None, live: bool = False,
                application_id: str = "emrac_testbed", recording_id: str | None = None
                ) -> None:
    """Write ``runs`` into one recording: to ``path`` (.rrd, complete or absent: the
    caller passes a temporary path and renames it) and/or streamed to a running viewer.
    ``recording_id`` should be unique per run (two recordings with one id merge in the
    viewer); by default it is made of the first run's name, the time and a random tag."""
    bases = [""] if len(runs) == 1 else [f"cases/{r.name}/" for r in runs]
    if recording_id is None:
        recording_id = f"{runs[0].name}-{len(runs)}-{time.strftime('%Y%m%dT%H%M%S')}"
    recording_id += f"-{uuid.uuid4().hex[:6]}"  # two runs started in one second differ
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    own = runs[0].controller if controller_columns(runs[0].columns) else None
    bp = blueprint(bases, runs[0].track, tyres="tyre_fz" in runs[0].columns, controller=own)
    if path is not None:
        rec.save(str(path), default_blueprint=bp)
    if live:
        rec.connect_grpc(default_blueprint=bp)
    logged_tracks: set[bytes] = set()  # runs on one track (equal geometry): mesh it once
    for index, (run, base) in enumerate(zip(runs, bases, strict=True)):
        rec.log(f"{base}world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        geometry = hashlib.sha256(np.concatenate([run.track.x, run.track.y]).tobytes()
                                  ).digest()
        if geometry not in logged_tracks:
            _log_track(rec, base, run.track)
            logged_tracks.add(geometry)
        colour = CASE_COLOURS[index % len(CASE_COLOURS)] if len(runs) > 1 else None
        _log_run(rec, run, base, colour)
    rec.flush(timeout_sec=60.0 if live else 1e38)
    rec.disconnect()
