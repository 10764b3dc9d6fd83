"""Writes the project's own OpenDRIVE roads (tracks/data/banked-oval.xodr and hills.xodr):
python docs/make-roads.py. Each record's start pose is computed from the previous record
with the project's own importer, so the files are continuous by construction."""

import math
from pathlib import Path

import numpy as np

from tracks.opendrive import Geometry

DATA = Path(__file__).resolve().parents[1] / "tracks" / "data"
LANES = """<lanes><laneSection s="0">
<left><lane id="1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></left>
<center><lane id="0" type="none"/></center>
<right><lane id="-1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></right>
</laneSection></lanes>"""


def chain(records):
    """(kind, length, params) → geometry XML, each starting where the last ended."""
    s, x, y, hdg, out = 0.0, 0.0, 0.0, 0.0, []
    for kind, length, params in records:
        g = Geometry(s, x, y, hdg, length, kind, params)
        attrs = " ".join(f'{k}="{v!r}"' for k, v in params.items())
        out.append(f'<geometry s="{s!r}" x="{x!r}" y="{y!r}" hdg="{hdg!r}" '
                   f'length="{length!r}"><{kind} {attrs}/></geometry>')
        ex, ey, eh, _ = g.pose(np.array([length]))
        s, x, y, hdg = s + length, float(ex[0]), float(ey[0]), float(eh[0])
    return s, "\n".join(out)


def smooth(s0, length, v0, v1):
    """A cubic from v0 to v1 over ``length`` with zero slope at both ends."""
    dv = v1 - v0
    return (f'a="{v0!r}" b="0.0" c="{3 * dv / length ** 2!r}" d="{-2 * dv / length ** 3!r}"',
            s0)


def write(name, records, profile_tag, profile, description):
    length, geometry = chain(records)
    rows = "\n".join(f'<{profile_tag} s="{s!r}" {coeffs}/>' for coeffs, s in profile)
    wrapper = "lateralProfile" if profile_tag == "superelevation" else "elevationProfile"
    (DATA / f"{name}.xodr").write_text(f"""<?xml version="1.0" encoding="utf-8"?>
<!-- {description} Written by docs/make-roads.py. -->
<OpenDRIVE><header revMajor="1" revMinor="6" name="{name}"/>
<road id="1" length="{length!r}" junction="-1">
<planView>
{geometry}
</planView>
<{wrapper}>
{rows}
</{wrapper}>
{LANES}
</road></OpenDRIVE>
""")


def banked_oval(radius=80.0, straight=200.0, spiral=40.0, bank_degrees=10.0):
    bank = math.radians(bank_degrees)
    arc = (math.pi - spiral / radius) * radius  # each half turns by π
    half = [("line", straight, {}), ("spiral", spiral, {"curvStart": 0.0,
                                                        "curvEnd": 1 / radius}),
            ("arc", arc, {"curvature": 1 / radius}),
            ("spiral", spiral, {"curvStart": 1 / radius, "curvEnd": 0.0})]
    profile, s = [], 0.0
    for _ in range(2):  # banked into the left-hand turns: falling to the left, negative
        profile += [("a=\"0.0\" b=\"0.0\" c=\"0.0\" d=\"0.0\"", s),
                    smooth(s + straight, spiral, 0.0, -bank),
                    (f'a="{-bank!r}" b="0.0" c="0.0" d="0.0"', s + straight + spiral),
                    smooth(s + straight + spiral + arc, spiral, -bank, 0.0)]
        s += straight + 2 * spiral + arc
    write("banked-oval", half * 2, "superelevation", profile,
          f"A left-hand oval: {straight:g} m straights, {radius:g} m turns banked "
          f"{math.degrees(bank):g} degrees.")


def hills():
    records = [("line", 300.0, {}), ("arc", 150.0, {"curvature": 1 / 200}),
               ("line", 300.0, {}), ("arc", 150.0, {"curvature": -1 / 150}),
               ("line", 500.0, {})]
    heights = [0.0, 8.0, 0.0, 10.0, 2.0, 6.0, 0.0]
    step = 1400.0 / (len(heights) - 1)
    profile = [smooth(i * step, step, a, b) for i, (a, b) in
               enumerate(zip(heights, heights[1:], strict=False))]
    write("hills", records, "elevation", profile,
          "An open road over hills: crests 8 and 10 m high, slopes up to 7.5 %.")


if __name__ == "__main__":
    banked_oval()
    hills()
