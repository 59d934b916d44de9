"""MJCF snippets of the task props: shapes, tunnels, the crawl bar, letter boxes, trayboxes.

Each helper returns XML for ``<worldbody>`` (and, for letter boxes, ``<asset>``)
built from primitive geoms. Poses are planar: ``(x, y)`` on the floor and a yaw
about +z; a prop's local +x is its "through" axis (tunnel, bar) or the
direction its front face looks (letter box, traybox).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from more_ros.glyphs import letter_mask
from sim_bridge.go2_model import LOOSE_COLLISION, WORLD_COLLISION, xml_numbers

# Prop dimensions (m).
BALL_RADIUS_M = 0.12
CUBE_HALF_M = 0.12
CYLINDER_RADIUS_M = 0.10
CYLINDER_HALF_HEIGHT_M = 0.18
TUNNEL_HALF_LENGTH_M = 0.40
RECT_TUNNEL_INNER_HALF_WIDTH_M = 0.45
RECT_TUNNEL_HEIGHT_M = 0.60
TRI_TUNNEL_BASE_HALF_WIDTH_M = 0.60
TRI_TUNNEL_APEX_HEIGHT_M = 0.80
WALL_THICKNESS_M = 0.05
BAR_HALF_SPAN_M = 0.80
BAR_HALF_THICKNESS_M = 0.03
LETTER_BOX_HALF_M = 0.22
LETTER_TEXTURE_PX = 64
TRAYBOX_INNER_HALF_M = 0.30
TRAYBOX_WALL_HEIGHT_M = 0.08
TRAYBOX_WALL_THICKNESS_M = 0.02
PAYLOAD_BALL_RADIUS_M = 0.03
PAYLOAD_BALL_MASS_KG = 0.05


def _body(name: str, x: float, y: float, yaw: float, inner: str) -> str:
    return f'<body name="{name}" pos="{x:.4f} {y:.4f} 0" euler="0 0 {yaw:.5f}">{inner}</body>'


def shape_xml(name: str, shape: str, rgba, x: float, y: float, yaw: float = 0.0) -> str:
    """A ball, cube or cylinder standing on the floor (static)."""
    if shape == "ball":
        g = f'type="sphere" size="{BALL_RADIUS_M}" pos="0 0 {BALL_RADIUS_M}"'
    elif shape == "cube":
        g = f'type="box" size="{CUBE_HALF_M} {CUBE_HALF_M} {CUBE_HALF_M}" pos="0 0 {CUBE_HALF_M}"'
    elif shape == "cylinder":
        g = (f'type="cylinder" size="{CYLINDER_RADIUS_M} {CYLINDER_HALF_HEIGHT_M}" '
             f'pos="0 0 {CYLINDER_HALF_HEIGHT_M}"')
    else:
        raise ValueError(f"unknown shape {shape!r}")
    return _body(name, x, y, yaw, f'<geom name="{name}_geom" {g} rgba="{xml_numbers(rgba)}" {WORLD_COLLISION}/>')


def shape_radius_m(shape: str) -> float:
    """Footprint radius of a shape (for spacing and for reach distances)."""
    return {"ball": BALL_RADIUS_M, "cube": CUBE_HALF_M * math.sqrt(2), "cylinder": CYLINDER_RADIUS_M}[shape]


def obstacle_xml(name: str, rgba, x: float, y: float, yaw: float, half_size) -> str:
    """A box obstacle (go_avoid); half_size = (along x, along y, height/2)."""
    hz = half_size[2]
    return _body(name, x, y, yaw, f'<geom name="{name}_geom" type="box" size="{xml_numbers(half_size)}" pos="0 0 {hz}" '
                                  f'rgba="{xml_numbers(rgba)}" {WORLD_COLLISION}/>')


def tunnel_xml(name: str, shape: str, rgba, x: float, y: float, yaw: float) -> str:
    """A rectangle (two walls and a roof) or triangle (A-frame) tunnel; its axis is local +x."""
    L, t = TUNNEL_HALF_LENGTH_M, WALL_THICKNESS_M / 2
    c = f'rgba="{xml_numbers(rgba)}" {WORLD_COLLISION}'
    if shape == "rectangle":
        w, h = RECT_TUNNEL_INNER_HALF_WIDTH_M, RECT_TUNNEL_HEIGHT_M
        geoms = [
            f'<geom name="{name}_left" type="box" size="{L} {t} {h / 2}" pos="0 {w + t} {h / 2}" {c}/>',
            f'<geom name="{name}_right" type="box" size="{L} {t} {h / 2}" pos="0 {-w - t} {h / 2}" {c}/>',
            f'<geom name="{name}_roof" type="box" size="{L} {w + 2 * t} {t}" pos="0 0 {h + t}" {c}/>',
        ]
    elif shape == "triangle":
        w, h = TRI_TUNNEL_BASE_HALF_WIDTH_M, TRI_TUNNEL_APEX_HEIGHT_M
        half_slant = math.hypot(w, h) / 2
        geoms = []
        for side, sign in (("left", 1.0), ("right", -1.0)):
            angle = math.atan2(h, -sign * w)  # rotates the slab's local +y onto the slant
            geoms.append(f'<geom name="{name}_{side}" type="box" size="{L} {half_slant:.4f} {t}" '
                         f'pos="0 {sign * w / 2:.4f} {h / 2:.4f}" euler="{angle:.5f} 0 0" {c}/>')
    else:
        raise ValueError(f"unknown tunnel shape {shape!r}")
    return _body(name, x, y, yaw, "".join(geoms))


def tunnel_inner_half_width_m(shape: str, height_m: float = 0.3) -> float:
    """Free half width at a height (the triangle narrows towards its apex)."""
    if shape == "rectangle":
        return RECT_TUNNEL_INNER_HALF_WIDTH_M
    return TRI_TUNNEL_BASE_HALF_WIDTH_M * (1 - height_m / TRI_TUNNEL_APEX_HEIGHT_M)


def bar_xml(name: str, rgba, x: float, y: float, yaw: float, underside_m: float) -> str:
    """The crawl bar: a horizontal beam across local y on two posts; crossing is along local +x."""
    t, s = BAR_HALF_THICKNESS_M, BAR_HALF_SPAN_M
    top = underside_m + 2 * t
    c = WORLD_COLLISION
    post = 'rgba="0.3 0.3 0.3 1"'
    return _body(name, x, y, yaw,
                 f'<geom name="{name}_beam" type="box" size="{t} {s} {t}" pos="0 0 {underside_m + t:.4f}" '
                 f'rgba="{xml_numbers(rgba)}" {c}/>'
                 f'<geom name="{name}_post_left" type="box" size="0.04 0.04 {top / 2:.4f}" '
                 f'pos="0 {s + 0.04} {top / 2:.4f}" '
                 f'{post} {c}/>'
                 f'<geom name="{name}_post_right" type="box" size="0.04 0.04 {top / 2:.4f}" '
                 f'pos="0 {-s - 0.04} {top / 2:.4f}" {post} {c}/>')


def letter_box_asset_xml(name: str, rgba) -> str:
    """A cube texture (filled in after compiling by :func:`paint_letter`) and its material."""
    r, g, b = rgba[:3]
    n = LETTER_TEXTURE_PX
    return (f'<texture name="{name}_tex" type="cube" builtin="flat" width="{n}" height="{n}" '
            f'rgb1="{r:.3g} {g:.3g} {b:.3g}"/>'
            f'<material name="{name}_mat" texture="{name}_tex" reflectance="0"/>')


def letter_box_xml(name: str, x: float, y: float, yaw: float) -> str:
    h = LETTER_BOX_HALF_M
    return _body(name, x, y, yaw, f'<geom name="{name}_geom" type="box" size="{h} {h} {h}" pos="0 0 {h}" '
                                  f'material="{name}_mat" {WORLD_COLLISION}/>')


def paint_letter(model, texture_name: str, letter: str, rgba, letter_rgb=(0.05, 0.05, 0.05)) -> None:
    """Write ``letter`` onto every side face of a compiled cube texture (in place)."""
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, texture_name)
    w, nch, adr = model.tex_width[tid], model.tex_nchannel[tid], model.tex_adr[tid]
    mask = letter_mask(letter, w)[..., None]
    bg = np.array(rgba[:3], dtype=np.float32)
    fg = np.array(letter_rgb, dtype=np.float32)
    faces = model.tex_data[adr:adr + 6 * w * w * nch].reshape(6, w, w, nch)
    for face, orient in FACE_ORIENTATION.items():
        m = orient(mask)
        faces[face, :, :, :3] = np.rint(255 * (bg * (1 - m) + fg * m)).astype(np.uint8)


# The four side faces of a MuJoCo cube texture (+x, -x, +y, -y) and how to turn the bitmap
# on each so the letter reads upright to a viewer facing that side (measured by rendering an
# asymmetric test pattern: +x shows the array turned clockwise, -x anticlockwise, +y upside down).
FACE_ORIENTATION = {
    0: lambda m: np.rot90(m, 1), 1: lambda m: np.rot90(m, -1), 2: lambda m: np.rot90(m, 2), 3: lambda m: m,
}


def traybox_xml(name: str, rgba, x: float, y: float, yaw: float) -> str:
    """An open box on the floor (unload target)."""
    a, hw, t = TRAYBOX_INNER_HALF_M, TRAYBOX_WALL_HEIGHT_M / 2, TRAYBOX_WALL_THICKNESS_M / 2
    c = f'rgba="{xml_numbers(rgba)}" {WORLD_COLLISION}'
    walls = [((a + t, 0), (t, a + 2 * t)), ((-a - t, 0), (t, a + 2 * t)),
             ((0, a + t), (a, t)), ((0, -a - t), (a, t))]
    geoms = [f'<geom name="{name}_floor" type="box" size="{a + 2 * t} {a + 2 * t} 0.005" pos="0 0 0.005" {c}/>']
    geoms += [f'<geom name="{name}_wall{i}" type="box" size="{sx} {sy} {hw}" pos="{px} {py} {hw}" {c}/>'
              for i, ((px, py), (sx, sy)) in enumerate(walls)]
    return _body(name, x, y, yaw, "".join(geoms))


def payload_ball_xml(name: str, rgba) -> str:
    """The loose ball of the unload task (its pose is set after the robot is placed)."""
    r = PAYLOAD_BALL_RADIUS_M
    return (f'<body name="{name}" pos="0 0 1"><freejoint name="{name}_joint"/>'
            f'<geom name="{name}_geom" type="sphere" size="{r}" mass="{PAYLOAD_BALL_MASS_KG}" '
            f'friction="0.6 0.01 0.0005" condim="6" rgba="{xml_numbers(rgba)}" {LOOSE_COLLISION}/></body>')


class Placer:
    """Rejection sampling of non-overlapping planar positions."""

    def __init__(self, rng: np.random.Generator):
        self.rng, self.taken = rng, []

    def reserve(self, xy, radius_m: float) -> None:
        self.taken.append((np.asarray(xy, dtype=float), float(radius_m)))

    def free(self, xy, radius_m: float) -> bool:
        return all(np.linalg.norm(np.asarray(xy) - p) >= r + radius_m for p, r in self.taken)

    def sample(self, centre_xy, heading_rad: float, distance_m, bearing_rad, radius_m: float, tries: int = 200):
        """A free point at a distance/bearing (uniform ranges) from a centre and heading; reserves it."""
        for _ in range(tries):
            d = self.rng.uniform(*distance_m)
            b = heading_rad + self.rng.uniform(*bearing_rad)
            xy = np.asarray(centre_xy, dtype=float) + d * np.array([math.cos(b), math.sin(b)])
            if self.free(xy, radius_m):
                self.reserve(xy, radius_m)
                return xy
        raise RuntimeError("no free place for a prop: widen the suite's ranges or lower the distractor count")
