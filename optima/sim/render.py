"""Top-down pictures of the intersection: a PNG of one step, a GIF of an episode (PIL, no display)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from optima.sim.core import IntersectionVecEnv
from optima.sim.drivers import HUMAN, POLICY, SCRIPTED

COLOURS = {"road": (70, 70, 76), "grass": (44, 88, 52), "line": (235, 235, 235), "centre": (240, 200, 40),
           "zone": (92, 84, 60), "driving": (60, 130, 235), "crashed": (225, 50, 50), "in_zone": (245, 160, 40),
           "halted": (140, 40, 40), "arrived": (90, 230, 90), "lidar": (120, 255, 160), "human": (205, 70, 230),
           "scripted": (175, 175, 175)}
GROUP_COLOURS = ((255, 255, 255), (20, 20, 20), (0, 225, 225), (255, 150, 40), (150, 255, 90), (255, 120, 170))
"""the disc that marks each policy group's vehicles when several policies share the scene (cycled beyond six)"""


def _to_px(points: np.ndarray, scale: float, size: int) -> list[tuple[float, float]]:
    return [(size / 2 + x * scale, size / 2 - y * scale) for x, y in points]


@dataclass(frozen=True)
class Scene:
    """What one picture needs: road dimensions and per-vehicle arrays (from an env or a recording)."""

    box_half: float
    road_half_width: float
    arm_length: float
    corner_radius: float
    lane_width: float
    vehicle_length: float
    vehicle_width: float
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    present: np.ndarray
    halted: np.ndarray
    crashed: np.ndarray
    arrived: np.ndarray
    lidar_origin: int | None = None
    lidar_metres: np.ndarray | None = None  # [beams] of the lidar_origin vehicle
    title: str = ""
    driver: np.ndarray | None = None  # [N] optima.sim.drivers codes; None: the policy drives every slot
    label: np.ndarray | None = None  # [N] each slot's class, an index into class_names (-1: scripted)
    class_names: tuple[str, ...] = ()  # the policy groups', then "human"

    def marks(self) -> tuple[dict[int, tuple[int, int, int]], list[tuple[tuple[int, int, int], str]]]:
        """Who drives which vehicle, as a disc colour per marked slot and the legend entries of the classes in
        the scene: humans and scripted traffic are marked; the policy's own vehicles only when several policy
        groups share the scene (one colour each). An all-policy scene is drawn unmarked."""
        if self.driver is None:
            return {}, []
        driver = np.asarray(self.driver)
        groups = [name for name in self.class_names if name != "human"]
        colour_of = {HUMAN: COLOURS["human"], SCRIPTED: COLOURS["scripted"]}
        marks, seen = {}, set()
        for i in np.flatnonzero(self.present):
            code = int(driver[i])
            if code == POLICY and len(groups) > 1 and self.label is not None:
                key = ("group", int(self.label[i]))
                marks[i] = GROUP_COLOURS[key[1] % len(GROUP_COLOURS)]
            elif code in colour_of:
                key, marks[i] = ("driver", code), colour_of[code]
            else:
                continue
            seen.add(key)
        legend = [(GROUP_COLOURS[g % len(GROUP_COLOURS)], groups[g]) for g in range(len(groups))
                  if ("group", g) in seen]
        legend += [(COLOURS[name], name) for code, name in ((HUMAN, "human"), (SCRIPTED, "scripted"))
                   if ("driver", code) in seen]
        return marks, legend


def scene_of(env: IntersectionVecEnv, env_index: int = 0, lidar_vehicle: int | None = None,
             crashed: np.ndarray | None = None, title: str = "") -> Scene:
    geo, cfg, st, e = env.geo, env.config, env.state, env_index
    lidar = None
    if lidar_vehicle is not None and st.present[e, lidar_vehicle]:
        observers = np.zeros_like(st.alive)
        observers[e, lidar_vehicle] = True
        lidar = env.physics.lidar(st, observers)[e, lidar_vehicle]
    return Scene(driver=env.drivers[e].copy(), label=env.groups[e].copy(), class_names=env.class_names,
                 box_half=geo.box_half, road_half_width=geo.road_half_width, arm_length=geo.arm_length,
                 corner_radius=cfg.corner_radius, lane_width=cfg.lane_width, vehicle_length=cfg.vehicle_length,
                 vehicle_width=cfg.vehicle_width, x=st.x[e], y=st.y[e], heading=st.heading[e], present=st.present[e],
                 halted=st.halted[e], crashed=np.zeros_like(st.present[e]) if crashed is None else crashed,
                 arrived=st.arrived[e], lidar_origin=lidar_vehicle if lidar is not None else None, lidar_metres=lidar,
                 title=title or f"step {int(env.steps[e])}")


def draw_frame(env: IntersectionVecEnv, env_index: int = 0, size: int = 640, lidar_vehicle: int | None = None,
               crashed: np.ndarray | None = None, title: str = "") -> Image.Image:
    """The scene of environment `env_index`; vehicles coloured by state; optional lidar of one vehicle."""
    return draw_scene(scene_of(env, env_index, lidar_vehicle, crashed, title), size)


def draw_scene(sc: Scene, size: int = 640) -> Image.Image:
    extent = sc.box_half + sc.arm_length - 8.0  # far enough to show where vehicles arrive
    scale = size / (2 * extent)
    img = Image.new("RGB", (size, size), COLOURS["grass"])
    d = ImageDraw.Draw(img)
    hw, box, end = sc.road_half_width, sc.box_half, sc.box_half + sc.arm_length
    for rect in (((-hw, -end), (hw, end)), ((-end, -hw), (end, hw)), ((-box, -box), (box, box))):
        (x0, y0), (x1, y1) = _to_px(np.array(rect), scale, size)
        d.rectangle([x0, y1, x1, y0], fill=COLOURS["road"])
    for cx in (-box, box):
        for cy in (-box, box):
            r = sc.corner_radius * scale
            px, py = _to_px(np.array([[cx, cy]]), scale, size)[0]
            d.ellipse([px - r, py - r, px + r, py + r], fill=COLOURS["grass"])
    (zx0, zy0), (zx1, zy1) = _to_px(np.array([[-box, -box], [box, box]]), scale, size)
    d.rectangle([zx0, zy1, zx1, zy0], outline=COLOURS["zone"], width=2)
    for k in range(4):
        c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
        rot = np.array([[c, -s], [s, c]])
        d.line(_to_px((rot @ np.array([[0.0, -box], [0.0, -end]]).T).T, scale, size), fill=COLOURS["centre"], width=2)
        for lane_edge in (sc.lane_width, -sc.lane_width):
            for y0 in np.arange(box + 2, end, 6.0):
                seg = (rot @ np.array([[lane_edge, -y0], [lane_edge, -y0 - 3]]).T).T
                d.line(_to_px(seg, scale, size), fill=COLOURS["line"], width=1)
    if sc.lidar_origin is not None and sc.lidar_metres is not None:
        i = sc.lidar_origin
        beams = len(sc.lidar_metres)
        origin = np.array([sc.x[i], sc.y[i]])
        for a, r in zip(sc.heading[i] + np.arange(beams) * 2 * np.pi / beams, sc.lidar_metres):
            tip = origin + r * np.array([np.cos(a), np.sin(a)])
            d.line(_to_px(np.array([origin, tip]), scale, size), fill=COLOURS["lidar"], width=1)
    in_zone = (np.abs(sc.x) <= box) & (np.abs(sc.y) <= box)
    marks, driver_legend = sc.marks()
    hl, hwv = sc.vehicle_length / 2, sc.vehicle_width / 2
    for i in np.flatnonzero(sc.arrived & ~sc.present):  # where each arrived vehicle left the scene
        c, s = np.cos(sc.heading[i]), np.sin(sc.heading[i])
        corners = np.array([[hl, hwv], [hl, -hwv], [-hl, -hwv], [-hl, hwv]]) @ np.array([[c, s], [-s, c]])
        d.polygon(_to_px(corners + [sc.x[i], sc.y[i]], scale, size), outline=COLOURS["arrived"])
    for i in np.flatnonzero(sc.present):
        colour = COLOURS["in_zone"] if in_zone[i] else COLOURS["driving"]
        if sc.halted[i]:
            colour = COLOURS["halted"]
        elif sc.crashed[i]:
            colour = COLOURS["crashed"]
        c, s = np.cos(sc.heading[i]), np.sin(sc.heading[i])
        rot = np.array([[c, s], [-s, c]])
        corners = np.array([[hl, hwv], [hl, -hwv], [-hl, -hwv], [-hl, hwv]]) @ rot + [sc.x[i], sc.y[i]]
        d.polygon(_to_px(corners, scale, size), fill=colour, outline=(20, 20, 20))
        nose = np.array([[hl, 0.0], [hl - 1.2, 0.0]]) @ rot + [sc.x[i], sc.y[i]]
        d.line(_to_px(nose, scale, size), fill=(255, 255, 255), width=2)
        if sc.crashed[i]:  # a contact this step: ringed, so it shows on any background
            d.polygon(_to_px(corners * 1.0, scale, size), outline=(255, 230, 60))
        if i in marks:  # who drives it: a disc in the middle, the fill keeps showing the vehicle's state
            px, py = _to_px(np.array([[sc.x[i], sc.y[i]]]), scale, size)[0]
            r = max(2.5, 0.75 * sc.vehicle_width / 2 * scale)
            d.ellipse([px - r, py - r, px + r, py + r], fill=marks[i], outline=(10, 10, 10))
    # vehicles beyond the drawn extent (reversing out, or off the road far away): a marker at the edge
    outside = sc.present & ((np.abs(sc.x) > extent) | (np.abs(sc.y) > extent))
    for i in np.flatnonzero(outside):
        px, py = _to_px(np.clip([[sc.x[i], sc.y[i]]], -extent, extent), scale, size)[0]
        px, py = min(max(px, 4), size - 5), min(max(py, 22), size - 22)
        d.polygon([(px - 4, py), (px, py - 4), (px + 4, py), (px, py + 4)], fill=COLOURS["crashed"])
    humans = 0 if sc.driver is None else int((sc.present & (np.asarray(sc.driver) == HUMAN)).sum())
    counts = (f"{f'humans {humans}  ' if humans else ''}arrived {int(sc.arrived.sum())}  in contact {int((sc.present & sc.crashed).sum())}  "
              f"halted {int((sc.present & sc.halted).sum())}  in zone {int((sc.present & in_zone).sum())}  "
              f"off canvas {int(outside.sum())}")
    d.rectangle([0, 0, size, 18], fill=(0, 0, 0))
    d.text((6, 3), f"{sc.title}   {counts}", fill=(255, 255, 255))
    _legend(d, size, driver_legend)
    return img


LEGEND = (("driving", "driving"), ("in_zone", "in conflict zone"), ("crashed", "in contact this step"),
          ("halted", "halted (stop mode)"), ("arrived", "arrived (outline)"), ("lidar", "lidar"))


def _legend(d: ImageDraw.ImageDraw, size: int, drivers: list[tuple[tuple[int, int, int], str]] = ()) -> None:
    """The states' colours (squares), then who drives (discs), in as many rows of the footer as they need."""
    entries = [(COLOURS[key], label, False) for key, label in LEGEND]
    entries += [(colour, f"driven by: {label}" if k == 0 else label, True) for k, (colour, label) in enumerate(drivers)]
    rows, x = [[]], 6
    for colour, label, disc in entries:
        width = 13 + int(d.textlength(label)) + 14
        if x + width > size and rows[-1]:
            rows, x = rows + [[]], 6
        rows[-1].append((x, colour, label, disc))
        x += width
    top = size - 18 * len(rows)
    d.rectangle([0, top, size, size], fill=(0, 0, 0))
    for r, row in enumerate(rows):
        y = top + 18 * r
        for x, colour, label, disc in row:
            (d.ellipse if disc else d.rectangle)([x, y + 5, x + 9, y + 14], fill=colour)
            d.text((x + 13, y + 3), label, fill=(255, 255, 255))


def gif_from_frames(frames: list[Image.Image], path: Path, fps: float) -> None:
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)


def gif_from_mcap(mcap_path: Path, gif_path: Path, every: int = 2, lidar_vehicle: int | None = None) -> int:
    """Turn an `optima eval --record` MCAP file into a GIF; returns the number of frames."""
    from optima.sim.recording import read_frames

    images = []
    for k, f in enumerate(read_frames(mcap_path)):
        if k % every:
            continue
        beams = f.lidar_beams
        n = len(f.x)
        lidar = None
        if lidar_vehicle is not None and beams and f.present[lidar_vehicle]:
            lidar = np.asarray(f.lidar).reshape(n, beams)[lidar_vehicle] * f.lidar_range
        sc = Scene(box_half=f.box_half, road_half_width=f.road_half_width, arm_length=f.arm_length,
                   corner_radius=f.corner_radius, lane_width=f.lane_width, vehicle_length=f.vehicle_length,
                   vehicle_width=f.vehicle_width, x=np.asarray(f.x), y=np.asarray(f.y), heading=np.asarray(f.heading),
                   present=np.asarray(f.present, bool), halted=np.asarray(f.halted, bool),
                   crashed=np.asarray(f.crashed, bool), arrived=np.asarray(f.arrived, bool), lidar_origin=lidar_vehicle if lidar is not None else None,
                   lidar_metres=lidar, title=f"episode {f.episode} step {f.step}",
                   driver=np.asarray(f.driver) if len(f.driver) == n else None,
                   label=np.asarray(f.class_label) if len(f.class_label) == n else None,
                   class_names=tuple(f.class_names))
        images.append(draw_scene(sc))
    if not images:
        raise ValueError(f"{mcap_path} holds no scene frames")
    gif_from_frames(images, gif_path, fps=10 / every)
    return len(images)


def record_episode(env: IntersectionVecEnv, policy, steps: int, seed: int = 0, png: Path | None = None,
                   gif: Path | None = None, lidar_vehicle: int | None = None, frame_every: int = 2,
                   png_step: int | None = None, progress=None) -> dict[str, float]:
    """Run one episode of env 0 with `policy(env, result) -> actions`, write a GIF and/or a PNG.

    The PNG shows step `png_step`, by default the middle of the episode as it actually ran.
    """
    result = env.reset(seed=seed)
    frames, metrics = {0: draw_frame(env, lidar_vehicle=lidar_vehicle)}, {}
    for t in range(1, steps + 1):
        result = env.step(policy(env, result))
        if result.env_done[0]:
            metrics = result.episode_metrics[0]
            break
        if t % frame_every == 0 or t == png_step:
            frames[t] = draw_frame(env, lidar_vehicle=lidar_vehicle, crashed=result.events["crash"][0] > 0)
        if progress is not None:
            progress(t)
    if png is not None:
        shown = [t for t in frames if t % frame_every == 0]
        key = png_step if png_step in frames else shown[len(shown) // 2]
        frames[key].save(png)
    if gif is not None:
        gif_from_frames([frames[t] for t in sorted(frames) if t % frame_every == 0], gif,
                        fps=env.config.policy_frequency / frame_every)
    return metrics
