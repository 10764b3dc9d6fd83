"""Track geometry: layout, projection, look-ahead offsets, speed profile, mesh, loaders."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tracks
from tracks import InputError, Layout, TrackProjector, corner, straight

CIRCUITS = {"IMS": 4022, "Monza": 5790, "BrandsHatch": 3905, "Budapest": 4377,
            "Norisring": 2296, "Suzuka": 5803}


@pytest.fixture(scope="module")
def gaydon():
    return tracks.gaydon()


@pytest.fixture(scope="module")
def brands():
    return tracks.load_track("brandshatch")


def test_gaydon_figures(gaydon):
    assert gaydon.length == pytest.approx(3890, abs=10)
    x0, x1, y0, y1 = gaydon.bounds
    assert x0 >= -1405 and x1 <= 405 and y0 >= -500 and y1 <= 1515
    assert gaydon.curvature.min() == pytest.approx(-0.015, abs=5e-4)
    assert gaydon.curvature.max() == pytest.approx(0.010, abs=5e-4)
    assert not gaydon.closed


@given(turn_deg=st.floats(5, 270), radius=st.floats(20, 500), lc=st.floats(1, 60),
       sign=st.sampled_from([-1, 1]))
@settings(max_examples=40, deadline=None)
def test_corner_turns_exactly_its_angle(turn_deg, radius, lc, sign):
    turn = sign * math.radians(turn_deg)
    kappa = sign / radius
    if abs(turn) / abs(kappa) < lc:
        with pytest.raises(ValueError):
            corner(turn, kappa, lc)
        return
    layout = Layout("c", tuple(straight(10) + corner(turn, kappa, lc) + straight(10)))
    assert layout.heading_at(np.array([layout.length]))[0] == pytest.approx(turn, abs=1e-12)
    line = layout.centreline(spacing=0.5)
    # Positions are integrated from the heading: the end direction of the sampled path
    # agrees with the exact turn.
    end_dir = math.atan2(line.y[-1] - line.y[-2], line.x[-1] - line.x[-2])
    assert tracks.wrap_angle(end_dir - turn) == pytest.approx(0, abs=1e-6)


def test_layout_positions_match_a_circle():
    radius = 50.0
    layout = Layout("circle", tuple(straight(1e-3) + [tracks.Segment(2 * math.pi * radius,
                                                                      1 / radius, 1 / radius)]))
    line = layout.centreline(spacing=0.5)
    r = np.hypot(line.x - 1e-3, line.y - radius)
    assert np.abs(r - radius).max() < 1e-6


def _points_at(track, s, d):
    x, y = track.position_at(s)
    nx, ny = -np.sin(track.heading_at(s)), np.cos(track.heading_at(s))
    return x + d * nx, y + d * ny


@given(s=st.floats(1, 3880), d=st.floats(-6, 6), dpsi=st.floats(-0.3, 0.3))
@settings(max_examples=200, deadline=None)
def test_projection_recovers_known_points(gaydon, s, d, dpsi):
    proj = TrackProjector(gaydon)
    x, y = _points_at(gaydon, s, d)
    psi = float(gaydon.heading_at(s)) + dpsi
    hint = int(s / gaydon.spacing) + 15  # a hint some metres off still converges locally
    p = proj.project(float(x), float(y), psi, hint=hint)
    assert p.s == pytest.approx(s, abs=2e-3)
    assert p.lateral_offset == pytest.approx(d, abs=1e-3)
    assert p.heading_error == pytest.approx(dpsi, abs=1e-3)


@given(s=st.floats(-40, 40), d=st.floats(-5, 5))
@settings(max_examples=100, deadline=None)
def test_projection_across_the_seam_of_a_closed_loop(brands, s, d):
    proj = TrackProjector(brands)
    s = s % brands.length
    x, y = _points_at(brands, s, d)
    p = proj.project(float(x), float(y), float(brands.heading_at(s)), hint=0)
    ds = (p.s - s + brands.length / 2) % brands.length - brands.length / 2
    assert ds == pytest.approx(0, abs=0.05)
    assert p.lateral_offset == pytest.approx(d, abs=0.01)


def test_projection_stays_on_its_branch_where_the_track_crosses():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tracks.InputWarning)
        suzuka = tracks.load_track("suzuka")
    crossing = tracks.self_intersection(suzuka)
    assert crossing is not None
    d2 = (suzuka.x - crossing[0]) ** 2 + (suzuka.y - crossing[1]) ** 2
    near = np.flatnonzero(d2 < 25.0)
    branches = [near[0], near[np.argmax(np.diff(near)) + 1]]
    proj = TrackProjector(suzuka)
    for i in branches:
        s = suzuka.s[i]
        x, y = _points_at(suzuka, s, 1.0)
        p = proj.project(float(x), float(y), float(suzuka.heading[i]), hint=int(i) - 10)
        assert p.s == pytest.approx(s, abs=0.05)
        assert p.lateral_offset == pytest.approx(1.0, abs=0.01)


def test_global_start_uses_heading_to_pick_the_branch():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tracks.InputWarning)
        suzuka = tracks.load_track("suzuka")
    proj = TrackProjector(suzuka)
    cx, cy = tracks.self_intersection(suzuka)
    d2 = (suzuka.x - cx) ** 2 + (suzuka.y - cy) ** 2
    for i in np.flatnonzero(d2 < 4.0)[[0, -1]]:
        got = proj.nearest_index(suzuka.x[i], suzuka.y[i], suzuka.heading[i])
        assert abs(suzuka.s[got] - suzuka.s[i]) < 3.0


@given(s=st.floats(5, 3800), d=st.floats(-3, 3), dpsi=st.floats(-0.2, 0.2),
       ahead=st.floats(0, 30))
@settings(max_examples=200, deadline=None)
def test_lateral_offset_along_a_direction(gaydon, s, d, dpsi, ahead):
    """The returned offset puts the point back on the path, exactly along the line."""
    proj = TrackProjector(gaydon)
    x, y = _points_at(gaydon, s, d)
    psi = float(gaydon.heading_at(s)) + dpsi
    px, py = x + ahead * math.cos(psi), y + ahead * math.sin(psi)
    p = proj.project(float(x), float(y), psi, hint=None)
    offset, i = proj.lateral_offset_along(float(px), float(py), psi, p.index)
    qx, qy = px - offset * math.sin(psi), py + offset * math.cos(psi)
    q = proj.project(float(qx), float(qy), psi, hint=i)
    assert abs(q.lateral_offset) < 2e-3


def test_cross_track_error_on_a_straight_is_the_offset():
    layout = Layout("line", tuple(straight(100.0)))
    proj = TrackProjector(layout.centreline())
    offset, _ = proj.lateral_offset_along(50.0, -1.2, 0.0, 10)
    assert offset == pytest.approx(1.2, abs=1e-12)  # path to the left: positive
    offset, _ = proj.lateral_offset_along(50.0, -1.0, math.radians(30), 10)
    assert offset == pytest.approx(1.0 / math.cos(math.radians(30)), abs=1e-9)


def test_compiled_walks_wrap_clamp_and_hand_far_hints_back(gaydon, brands):
    """The compiled walks read hints as Python's index arithmetic does (a closed track
    wraps, an open one clamps; numpy integers are indices too), and answer None where the
    foot lies beyond their reach, which the projector then finds by a global search."""
    loop = TrackProjector(brands)
    n = brands.size
    far = n // 2  # half a lap from sample 0: beyond a walk's reach
    x, y = _points_at(brands, float(brands.s[far]) + 0.2, -0.5)
    x, y, psi = float(x), float(y), float(brands.heading[far])
    here = loop.project_near(x, y, psi, far)
    assert here is not None
    assert loop.project_near(x, y, psi, far + n) == here
    assert loop.project_near(x, y, psi, np.int64(far - n)) == here
    assert loop.offset_near(x, y, psi, far - 3 * n) == loop.offset_near(x, y, psi, far)
    line = TrackProjector(gaydon)
    m = gaydon.size
    assert line.project_near(0.0, 0.0, 0.0, -m) == line.project_near(0.0, 0.0, 0.0, 0)
    end_x, end_y = float(gaydon.x[-1]), float(gaydon.y[-1])
    assert line.project_near(end_x, end_y, 0.0, 10 * m) == \
        line.project_near(end_x, end_y, 0.0, m - 2)
    # From a hint half a lap away: None, and found again globally.
    assert loop.project_near(x, y, psi, 0) is None
    p = loop.project(x, y, psi, hint=0)
    assert p.s == pytest.approx(float(brands.s[far]) + 0.2, abs=0.01)
    assert p.lateral_offset == pytest.approx(-0.5, abs=0.01)
    assert loop.offset_near(x, y, psi, 0) is None
    offset, i = loop.lateral_offset_along(x, y, psi, 0)
    assert offset == pytest.approx(0.5, abs=0.01) and abs(i - far) <= 1
    with pytest.raises(ValueError, match="kappa has 2 samples"):
        tracks.projection.Walker([0.0, 1.0, 2.0], [0.0] * 3, [0.0] * 3, [0.0] * 2,
                                 [0.0, 1.0, 2.0], False, 2.0)


def test_speed_profile_respects_its_limits(gaydon):
    limits = tracks.SpeedLimits()
    prof = tracks.speed_profile(gaydon, limits)
    v, s = prof.speed, prof.s
    assert v.min() == pytest.approx(10.0, abs=1e-9) and v.max() <= 20.0 + 1e-9
    assert np.all(v**2 * np.abs(gaydon.curvature) <= limits.lateral_accel * (1 + 1e-9))
    dv2 = np.diff(v**2) / (2 * np.diff(s))
    assert dv2.max() <= limits.accel + 1e-9 and dv2.min() >= -limits.brake - 1e-9
    assert 230 <= prof.duration <= 255


@given(alat=st.floats(0.5, 6), accel=st.floats(0.1, 3), brake=st.floats(0.1, 3),
       mu=st.floats(0.2, 1.2))
@settings(max_examples=15, deadline=None)
def test_speed_profile_limits_hold_on_a_closed_circuit(brands, alat, accel, brake, mu):
    limits = tracks.SpeedLimits(v_max=40, lateral_accel=alat, accel=accel, brake=brake,
                                friction=mu)
    prof = tracks.speed_profile(brands, limits)
    v = np.append(prof.speed, prof.speed[0])
    ds = np.diff(np.append(brands.s, brands.length))
    dv2 = np.diff(v**2) / (2 * ds)
    assert dv2.max() <= accel * (1 + 1e-9) and dv2.min() >= -brake * (1 + 1e-9)
    alat_eff = min(alat, 0.5 * mu * 9.81)
    assert np.all(prof.speed**2 * np.abs(brands.curvature) <= alat_eff * (1 + 1e-9))


@pytest.mark.parametrize("name", ["gaydon", "norisring", "monza"])
def test_mesh_has_no_degenerate_or_flipped_triangles(name):
    track = tracks.load_track(name)
    mesh = tracks.road_mesh(track)
    for part in mesh.parts:
        areas = tracks.triangle_areas(part)
        assert len(part.faces) > 100
        assert areas.min() > 1e-3, part.name
        assert np.all(part.normals[:, 2] == 1.0)
        assert part.faces.max() < len(part.vertices)


def test_road_strip_is_watertight_along_its_length(brands):
    road = tracks.road_mesh(brands).road
    n = len(road.vertices) // 2
    # Every interior edge along the strip is shared by exactly two triangles.
    edges = np.sort(np.concatenate([road.faces[:, [0, 1]], road.faces[:, [1, 2]],
                                    road.faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    # closed strip: only the two long boundaries are single edges (n each)
    assert (counts == 1).sum() == 2 * n
    assert counts.max() == 2


def test_tight_corner_offsets_are_clamped():
    layout = Layout("hairpin", tuple(straight(5) + corner(math.pi, 1 / 4.0, 2.0) + straight(5)),
                    width=7.3, verge=3.0)
    mesh = tracks.road_mesh(layout.centreline(0.25), station_spacing=0.5)
    for part in mesh.parts:
        assert tracks.triangle_areas(part).min() > 0


@pytest.mark.parametrize("name,length", CIRCUITS.items())
def test_shipped_circuits_load(name, length):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        track = tracks.load_track(name.lower())
    assert track.closed
    assert track.length == pytest.approx(length, rel=0.01)
    closing = math.hypot(track.x[-1] - track.x[0], track.y[-1] - track.y[0])
    assert closing < 2 * track.spacing
    crossed = [w for w in caught if issubclass(w.category, tracks.InputWarning)]
    assert bool(crossed) == (name == "Suzuka")


BAD_CSV = [
    ("x,y\n1,2\n", "wrong header", 1),
    ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "".join(f"{i},0,5,5\n" for i in range(5)),
     "only 5 points", None),
    ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "".join(f"{i},0,5,5\n" for i in range(12))
     + "abc,1,2,3\n", "non-numeric", 14),
    ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "".join(f"{i},0,5,5\n" for i in range(12))
     + "13,nan,5,5\n", "non-finite", 14),
    ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "".join(f"{i},0,5,5\n" for i in range(12))
     + "11,0,5,5\n", "repeats", 14),
    ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "".join(f"{i},0,5,5\n" for i in range(12))
     + "13,0,5\n", "expected 4", 14),
]


@pytest.mark.parametrize("text,message,line", BAD_CSV)
def test_bad_csv_names_file_line_and_problem(tmp_path, text, message, line):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        tracks.load_tumftm_csv(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)
    if line is not None:
        assert f"bad.csv:{line}:" in str(err.value)


def test_unsteerable_track_is_refused(tmp_path):
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    path = tmp_path / "tiny.csv"
    rows = "".join(f"{3*math.cos(a)},{3*math.sin(a)},2,2\n" for a in t)
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + rows)
    with pytest.raises(InputError, match="more than the car can steer"):
        tracks.load_tumftm_csv(path, max_curvature=0.2)
