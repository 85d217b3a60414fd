"""Top-down pictures of the intersection: a PNG of one step, a GIF of an episode (PIL, no display)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from optima.sim.core import IntersectionVecEnv

COLOURS = {"road": (70, 70, 76), "grass": (44, 88, 52), "line": (235, 235, 235), "centre": (240, 200, 40),
           "zone": (92, 84, 60), "driving": (60, 130, 235), "crashed": (225, 50, 50), "in_zone": (245, 160, 40),
           "halted": (140, 40, 40), "arrived": (90, 230, 90), "lidar": (120, 255, 160)}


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


def scene_of(env: IntersectionVecEnv, env_index: int = 0, lidar_vehicle: int | None = None,
             crashed: np.ndarray | None = None, title: str = "") -> Scene:
    geo, cfg, st, e = env.geo, env.config, env.state, env_index
    lidar = None
    if lidar_vehicle is not None and st.present[e, lidar_vehicle]:
        observers = np.zeros_like(st.alive)
        observers[e, lidar_vehicle] = True
        lidar = env.physics.lidar(st, observers)[e, lidar_vehicle]
    return Scene(box_half=geo.box_half, road_half_width=geo.road_half_width, arm_length=geo.arm_length,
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
    # vehicles beyond the drawn extent (reversing out, or off the road far away): a marker at the edge
    outside = sc.present & ((np.abs(sc.x) > extent) | (np.abs(sc.y) > extent))
    for i in np.flatnonzero(outside):
        px, py = _to_px(np.clip([[sc.x[i], sc.y[i]]], -extent, extent), scale, size)[0]
        px, py = min(max(px, 4), size - 5), min(max(py, 22), size - 22)
        d.polygon([(px - 4, py), (px, py - 4), (px + 4, py), (px, py + 4)], fill=COLOURS["crashed"])
    counts = (f"arrived {int(sc.arrived.sum())}  in contact {int((sc.present & sc.crashed).sum())}  "
              f"halted {int((sc.present & sc.halted).sum())}  in zone {int((sc.present & in_zone).sum())}  "
              f"off canvas {int(outside.sum())}")
    d.rectangle([0, 0, size, 18], fill=(0, 0, 0))
    d.text((6, 3), f"{sc.title}   {counts}", fill=(255, 255, 255))
    _legend(d, size)
    return img


LEGEND = (("driving", "driving"), ("in_zone", "in conflict zone"), ("crashed", "in contact this step"),
          ("halted", "halted (stop mode)"), ("arrived", "arrived (outline)"), ("lidar", "lidar"))


def _legend(d: ImageDraw.ImageDraw, size: int) -> None:
    d.rectangle([0, size - 18, size, size], fill=(0, 0, 0))
    x = 6
    for key, label in LEGEND:
        d.rectangle([x, size - 13, x + 9, size - 4], fill=COLOURS[key])
        d.text((x + 13, size - 15), label, fill=(255, 255, 255))
        x += 13 + int(d.textlength(label)) + 14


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
                   lidar_metres=lidar, title=f"episode {f.episode} step {f.step}")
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
