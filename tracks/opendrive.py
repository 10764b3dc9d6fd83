"""OpenDRIVE import: a road's reference line, its elevation and banking, and the road's
edges from its driving lanes, as a centreline.

Supported (ASAM OpenDRIVE 1.4–1.8): ``planView`` geometry records ``line``, ``arc``,
``spiral`` (a clothoid, evaluated with Fresnel integrals), ``poly3`` and ``paramPoly3``
(``pRange`` ``arcLength`` or ``normalized``); ``elevationProfile/elevation`` and
``lateralProfile/superelevation`` cubic polynomials (z(s) in m, bank angle in rad, positive
rolling the road to the right); the widths of the driving lanes of each ``laneSection``.
The path to drive is the middle of the driving lanes; one road, or a chain of roads by id
(``FILE.xodr#1,2``), each continuing where the last ended. Junctions, lane offsets and other
records that change the driving surface are refused with one line naming the record.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import fresnel

from .centreline import Centreline
from .errors import InputError, read_text

SPACING = 0.5  # m between the centreline's samples
MAX_SIZE = 1e6  # m: coordinates and lengths beyond this are not a road
MAX_CURVATURE = 10.0  # 1/m: a radius under 10 cm is not a road
FINE = 0.05  # m between the points a poly3 or paramPoly3 is integrated on


@dataclass(frozen=True)
class Geometry:
    """One ``planView`` record: start s, x, y, heading, length, its ``kind`` and
    parameters."""

    s: float
    x: float
    y: float
    hdg: float
    length: float
    kind: str
    params: dict

    def pose(self, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """x, y, heading and curvature at distances ``ds`` (0 … length) along it."""
        p = self.params
        if self.kind == "line":
            return _arc(self, ds, 0.0)
        if self.kind == "arc":
            return _arc(self, ds, p["curvature"])
        if self.kind == "spiral":
            return _spiral(self, ds, p["curvStart"], p["curvEnd"])
        return _polynomial(self, ds)


def _arc(g: Geometry, ds: np.ndarray, k: float):
    if abs(k) < 1e-12:
        x, y = g.x + ds * math.cos(g.hdg), g.y + ds * math.sin(g.hdg)
        return x, y, np.full_like(ds, g.hdg), np.zeros_like(ds)
    heading = g.hdg + k * ds
    x = g.x + (np.sin(heading) - math.sin(g.hdg)) / k
    y = g.y - (np.cos(heading) - math.cos(g.hdg)) / k
    return x, y, heading, np.full_like(ds, k)


def _spiral(g: Geometry, ds: np.ndarray, k0: float, k1: float):
    """A clothoid, κ(s) = κ0 + c·s: θ(s) = θ0 + κ0·s + c·s²/2, written as a shifted
    standard clothoid so that x and y are differences of Fresnel integrals."""
    c = (k1 - k0) / g.length
    if abs(c) < 1e-15:
        return _arc(g, ds, k0)
    heading = g.hdg + k0 * ds + 0.5 * c * ds * ds
    # θ = a + (c/2)·u², u = s + κ0/c; with t = u·√(|c|/π): θ = a + σ·(π/2)·t²
    a = g.hdg - k0 * k0 / (2 * c)
    sigma = 1.0 if c > 0 else -1.0
    scale = math.sqrt(math.pi / abs(c))
    t0 = (k0 / c) / scale
    t = (ds + k0 / c) / scale
    S, C = fresnel(t)
    S0, C0 = fresnel(t0)
    dC, dS = C - C0, S - S0
    x = g.x + scale * (math.cos(a) * dC - sigma * math.sin(a) * dS)
    y = g.y + scale * (math.sin(a) * dC + sigma * math.cos(a) * dS)
    return x, y, heading, k0 + c * ds


def _polynomial(g: Geometry, ds: np.ndarray):
    """poly3 (v(u), u along the local x axis) or paramPoly3 (u(p), v(p)), integrated on
    a fine grid by arc length and interpolated at ``ds``."""
    p = g.params
    if g.kind == "poly3":
        # u runs past the record's length: a curve is longer than its chord
        u = np.linspace(0.0, 1.5 * g.length, int(1.5 * g.length / FINE) + 2)
        v = p["a"] + u * (p["b"] + u * (p["c"] + u * p["d"]))
        du, dv = np.ones_like(u), p["b"] + u * (2 * p["c"] + 3 * u * p["d"])
        ddu, ddv = np.zeros_like(u), 2 * p["c"] + 6 * u * p["d"]
    else:
        top = g.length if p["pRange"] == "arcLength" else 1.0
        q = np.linspace(0.0, top, int(g.length / FINE) + 2)
        u = p["aU"] + q * (p["bU"] + q * (p["cU"] + q * p["dU"]))
        v = p["aV"] + q * (p["bV"] + q * (p["cV"] + q * p["dV"]))
        du, dv = p["bU"] + q * (2 * p["cU"] + 3 * q * p["dU"]), \
            p["bV"] + q * (2 * p["cV"] + 3 * q * p["dV"])
        ddu, ddv = 2 * p["cU"] + 6 * q * p["dU"], 2 * p["cV"] + 6 * q * p["dV"]
    speed = np.hypot(du, dv)
    # arc length by the trapezoid rule on the fine grid
    arc = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(
        u if g.kind == "poly3" else q))))
    if arc[-1] < g.length - 1e-6:
        raise ValueError("shorter than its declared length")
    lu, lv = np.interp(ds, arc, u), np.interp(ds, arc, v)
    local_heading = np.interp(ds, arc, np.unwrap(np.arctan2(dv, du)))
    curvature = np.interp(ds, arc, (du * ddv - dv * ddu) / np.maximum(speed, 1e-12) ** 3)
    ch, sh = math.cos(g.hdg), math.sin(g.hdg)  # local (u, v) → the inertial frame
    return (g.x + ch * lu - sh * lv, g.y + sh * lu + ch * lv, g.hdg + local_heading,
            curvature)


@dataclass(frozen=True)
class Cubic:
    """a + b·ds + c·ds² + d·ds³ from ``s`` on (an OpenDRIVE polynomial record)."""

    s: float
    a: float
    b: float
    c: float
    d: float

    def at(self, s: np.ndarray) -> np.ndarray:
        ds = s - self.s
        return self.a + ds * (self.b + ds * (self.c + ds * self.d))


def piecewise(records: list[Cubic], s: np.ndarray) -> np.ndarray:
    """Each s evaluated by the last record starting at or before it (0 before the first)."""
    out = np.zeros_like(s, dtype=float)
    for i, r in enumerate(records):
        end = records[i + 1].s if i + 1 < len(records) else np.inf
        mask = (s >= r.s) & (s < end) if i else (s < end)
        out[mask] = r.at(s[mask])
    return out


@dataclass
class Road:
    """A parsed road: its id, length, geometry records, elevation and banking records,
    and its lane sections' driving widths (s, left polynomials, right polynomials)."""

    id: str
    length: float
    geometry: list[Geometry]
    elevation: list[Cubic]
    superelevation: list[Cubic]
    sections: list[tuple[float, list[list[Cubic]], list[list[Cubic]]]]

    def sample(self, s: np.ndarray) -> dict[str, np.ndarray]:
        """x, y, heading, curvature, z, bank and the driving widths at ``s``."""
        x, y, hdg, kappa = (np.zeros_like(s) for _ in range(4))
        starts = np.array([g.s for g in self.geometry])
        which = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
        for i, g in enumerate(self.geometry):
            m = which == i
            if m.any():
                x[m], y[m], hdg[m], kappa[m] = g.pose(np.clip(s[m] - g.s, 0.0, g.length))
        left, right = np.zeros_like(s), np.zeros_like(s)
        for k, (s0, lanes_left, lanes_right) in enumerate(self.sections):
            end = self.sections[k + 1][0] if k + 1 < len(self.sections) else np.inf
            m = (s >= s0) & (s < end) if k else (s < end)
            for lanes, out in ((lanes_left, left), (lanes_right, right)):
                for widths in lanes:
                    out[m] += piecewise([Cubic(s0 + w.s, w.a, w.b, w.c, w.d) for w in widths],
                                        s[m])
        return {"x": x, "y": y, "heading": hdg, "curvature": kappa,
                "z": piecewise(self.elevation, s), "bank": piecewise(self.superelevation, s),
                "width_left": left, "width_right": right}


def _float(path: Path, element: ET.Element, key: str, where: str,
           default: float | None = None) -> float:
    text = element.get(key)
    if text is None:
        if default is not None:
            return default
        raise InputError(path, f"<{element.tag}> lacks the attribute {key!r}", where)
    try:
        value = float(text)
    except ValueError:
        raise InputError(path, f"{key}={text!r} is not a number", where) from None
    if not math.isfinite(value):
        raise InputError(path, f"{key}={text!r} is not a finite number", where)
    return value


UNSUPPORTED = ("laneOffset", "crossfall", "shape")


def parse(path: Path, road_ids: list[str] | None = None) -> list[Road]:
    """The chosen roads (by default the file's first) of an OpenDRIVE file, checked."""
    path = Path(path)
    text = read_text(path, "no such file (expected an OpenDRIVE .xodr file)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(path, f"not XML ({exc})") from None
    if root.tag != "OpenDRIVE":
        raise InputError(path, f"the root element is <{root.tag}>, not <OpenDRIVE>")
    roads = {r.get("id"): r for r in root.findall("road")}
    if not roads:
        raise InputError(path, "no <road> in the file")
    ids = road_ids or [next(iter(roads))]
    out = []
    for rid in ids:
        if rid not in roads:
            raise InputError(path, f"no road with id {rid!r}; the file has "
                             f"{', '.join(str(k) for k in roads)}")
        out.append(_road(path, roads[rid]))
    return out


def _road(path: Path, road: ET.Element) -> Road:
    rid = road.get("id", "?")
    where = f"road {rid}"
    if road.get("junction", "-1") not in ("-1", ""):
        raise InputError(path, "a road inside a junction cannot be driven as a track "
                         "(junctions are not supported)", where)
    for tag in UNSUPPORTED:
        if road.find(f".//{tag}") is not None:
            raise InputError(path, f"<{tag}> records are not supported", where)
    geometry = []
    plan = road.find("planView")
    if plan is None or not plan.findall("geometry"):
        raise InputError(path, "no <planView> geometry", where)
    for i, g in enumerate(plan.findall("geometry")):
        at = f"{where} geometry {i}"
        values = {k: _float(path, g, k, at) for k in ("s", "x", "y", "hdg", "length")}
        if values["length"] <= 0:
            raise InputError(path, f"length {values['length']:g} must be positive", at)
        for key, limit in (("s", MAX_SIZE), ("x", MAX_SIZE), ("y", MAX_SIZE),
                           ("length", MAX_SIZE), ("hdg", 1e3)):
            if abs(values[key]) > limit:
                raise InputError(path, f"{key}={values[key]:g} is out of range (|{key}| ≤ "
                                 f"{limit:g})", at)
        shape = [c for c in g if c.tag in ("line", "arc", "spiral", "poly3", "paramPoly3")]
        if len(shape) != 1:
            raise InputError(path, "expected one of <line>, <arc>, <spiral>, <poly3>, "
                             "<paramPoly3>", at)
        kind, record = shape[0].tag, shape[0]
        keys = {"line": (), "arc": ("curvature",), "spiral": ("curvStart", "curvEnd"),
                "poly3": ("a", "b", "c", "d"),
                "paramPoly3": ("aU", "bU", "cU", "dU", "aV", "bV", "cV", "dV")}[kind]
        params: dict = {k: _float(path, record, k, at) for k in keys}
        for key in ("curvature", "curvStart", "curvEnd"):
            if key in params and abs(params[key]) > MAX_CURVATURE:
                raise InputError(path, f"{key}={params[key]:g} is out of range (|κ| ≤ "
                                 f"{MAX_CURVATURE:g} 1/m)", at)
        if kind == "paramPoly3":
            params["pRange"] = record.get("pRange", "normalized")
            if params["pRange"] not in ("arcLength", "normalized"):
                raise InputError(path, f"pRange {params['pRange']!r}: expected arcLength "
                                 "or normalized", at)
        geometry.append(Geometry(kind=kind, params=params, **values))
    for a, b in zip(geometry, geometry[1:], strict=False):
        if b.s < a.s:
            raise InputError(path, f"geometry records out of order at s = {b.s:g}", where)

    def cubics(xpath: str, what: str) -> list[Cubic]:
        out = [Cubic(*(_float(path, e, k, f"{where} {what}") for k in ("s", "a", "b", "c", "d")))
               for e in road.findall(xpath)]
        return sorted(out, key=lambda c: c.s)

    sections = []
    for k, section in enumerate(road.findall("lanes/laneSection")):
        s0 = _float(path, section, "s", f"{where} laneSection {k}")
        sides = []
        for side in ("left", "right"):
            lanes = []
            for lane in section.findall(f"{side}/lane"):
                if lane.get("type") != "driving":
                    continue
                widths = [Cubic(*(_float(path, w, key, f"{where} lane {lane.get('id')} width")
                                  for key in ("sOffset", "a", "b", "c", "d")))
                          for w in lane.findall("width")]
                # a repeated width record (the same sOffset) counts once
                unique = {w.s: w for w in widths}
                lanes.append(sorted(unique.values(), key=lambda w: w.s))
            sides.append(lanes)
        sections.append((s0, sides[0], sides[1]))
    if not sections or not any(left or right for _, left, right in sections):
        raise InputError(path, "no driving lanes (the road's edges come from them)", where)
    length = _float(path, road, "length", where, default=sum(g.length for g in geometry))
    return Road(rid, length, geometry, cubics("elevationProfile/elevation", "elevation"),
                cubics("lateralProfile/superelevation", "superelevation"), sections)


def load_opendrive(spec: str | Path, *, spacing: float = SPACING, verge: float = 2.0,
                   max_curvature: float | None = None, **_ignored) -> Centreline:
    """A centreline from ``FILE.xodr`` or ``FILE.xodr#ID[,ID…]`` (roads chained in that
    order): the middle of the driving lanes, sampled every ``spacing`` metres, with z(s) and
    the bank angle on ``elevation`` and ``bank``."""
    text = str(spec)
    file, _, chain = text.partition("#")
    path = Path(file)
    roads = parse(path, [i.strip() for i in chain.split(",") if i.strip()] or None)
    try:
        with np.errstate(all="ignore"):
            return _centreline(path, chain, roads, spacing, verge, max_curvature)
    except (ValueError, OverflowError, ZeroDivisionError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(path, f"cannot evaluate the road's geometry ({exc})") from None


def _centreline(path: Path, chain: str, roads: list[Road], spacing: float, verge: float,
                max_curvature: float | None) -> Centreline:
    xs, ys, zs, banks, lefts, hs, ks = [], [], [], [], [], [], []
    prev_end = None
    for road in roads:
        total = sum(g.length for g in road.geometry)
        n = max(int(round(total / spacing)), 2)
        s = np.linspace(0.0, total, n + 1)
        p = road.sample(s)
        offset = 0.5 * (p["width_left"] - p["width_right"])  # to the driving lanes' middle
        nx, ny = -np.sin(p["heading"]), np.cos(p["heading"])
        # across a banked road (β + falling to the right): d·cos β out, d·sin β up
        out, up = offset * np.cos(p["bank"]), offset * np.sin(p["bank"])
        px, py = p["x"] + out * nx, p["y"] + out * ny
        p["z"] = p["z"] + up
        if prev_end is not None and math.hypot(px[0] - prev_end[0], py[0] - prev_end[1]) > 0.5:
            raise InputError(path, f"road {road.id} does not start where the previous road "
                             "ends (chain the roads in driving order)")
        sl = slice(1 if prev_end is not None else 0, None)
        # a path offset by d (left +) from a line of curvature κ turns at κ/(1 − d·κ)
        kappa = p["curvature"] / np.maximum(1.0 - out * p["curvature"], 1e-3)
        for out_list, values in ((xs, px), (ys, py), (zs, p["z"]), (banks, p["bank"]),
                                 (lefts, 0.5 * (p["width_left"] + p["width_right"])),
                                 (hs, p["heading"]), (ks, kappa)):
            out_list.append(values[sl])
        prev_end = (px[-1], py[-1])
    x, y = np.concatenate(xs), np.concatenate(ys)
    columns = [np.concatenate(c) for c in (zs, banks, lefts, ks)]
    columns.append(np.unwrap(np.concatenate(hs)))
    if not all(np.all(np.isfinite(a)) for a in (x, y, *columns)):
        raise InputError(path, "the road's geometry, elevation, banking or lane widths "
                         "evaluate to non-finite values")
    closed = bool(math.hypot(x[-1] - x[0], y[-1] - y[0]) < 2 * spacing)
    if closed:  # the loop's end repeats its start
        x, y, columns = x[:-1], y[:-1], [c[:-1] for c in columns]
    if np.min(columns[2]) <= 0:
        raise InputError(path, "the driving lanes have no width somewhere")
    # The middle of the lanes is longer or shorter than the reference line in the turns:
    # resample it at uniform arc length, as every centreline is.
    loop = (np.append(x, x[0]), np.append(y, y[0])) if closed else (x, y)
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(loop[0]), np.diff(loop[1])))))
    length = float(arc[-1])
    n = max(int(round(length / spacing)), 10)
    s = np.linspace(0.0, length, n + 1)
    if closed:
        s = s[:-1]
        turn = columns[4][-1] - columns[4][0]  # a loop's heading comes back 2π later
        columns = [np.append(c, c[0]) for c in columns[:4]] + \
            [np.append(columns[4], columns[4][0] + turn + (columns[4][-1] - columns[4][-2]))]
    # positions, heading and curvature (the geometry's own, not finite differences, which
    # ring at a line's jump onto an arc) at uniform arc length along the lanes' middle
    if not length > 0:
        raise InputError(path, "the road's reference line folds back on itself")
    x, y = np.interp(s, arc, loop[0]), np.interp(s, arc, loop[1])
    z, bank, half, curvature, heading = (np.interp(s, arc, c) for c in columns)
    heading = (heading + np.pi) % (2 * np.pi) - np.pi
    name = path.stem + (f"-{chain}" if chain else "")
    track = Centreline(name=name, s=s, x=x, y=y, heading=heading, curvature=curvature,
                       width_left=half, width_right=half, verge=verge, closed=closed,
                       length=length, elevation=z, bank=bank)
    if max_curvature is not None and np.abs(curvature).max() > max_curvature:
        worst = int(np.argmax(np.abs(curvature)))
        raise InputError(path, f"curvature {curvature[worst]:+.4f} 1/m at s = {s[worst]:.0f} m "
                         f"is more than the car can steer ({max_curvature:.4f} 1/m)")
    return track
