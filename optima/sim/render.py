"""Top-down pictures of the intersection: a PNG of one step, a GIF of an episode (PIL, no display)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from optima.sim.core import IntersectionVecEnv

COLOURS = {"road": (70, 70, 76), "grass": (44, 88, 52), "line": (235, 235, 235), "centre": (240, 200, 40),
           "zone": (92, 84, 60), "driving": (60, 130, 235), "crashed": (225, 50, 50), "in_zone": (245, 160, 40),
           "halted": (140, 40, 40), "lidar": (120, 255, 160)}


def _to_px(points: np.ndarray, scale: float, size: int) -> list[tuple[float, float]]:
    return [(size / 2 + x * scale, size / 2 - y * scale) for x, y in points]


def draw_frame(env: IntersectionVecEnv, env_index: int = 0, size: int = 640, lidar_vehicle: int | None = None,
               crashed: np.ndarray | None = None, title: str = "") -> Image.Image:
    """The scene of environment `env_index`; vehicles coloured by state; optional lidar of one vehicle."""
    geo, cfg, st = env.geo, env.config, env.state
    extent = geo.box_half + min(geo.arm_length, 45.0)
    scale = size / (2 * extent)
    img = Image.new("RGB", (size, size), COLOURS["grass"])
    d = ImageDraw.Draw(img)
    hw, box, end = geo.road_half_width, geo.box_half, geo.box_half + geo.arm_length
    for rect in (((-hw, -end), (hw, end)), ((-end, -hw), (end, hw)), ((-box, -box), (box, box))):
        (x0, y0), (x1, y1) = _to_px(np.array(rect), scale, size)
        d.rectangle([x0, y1, x1, y0], fill=COLOURS["road"])
    for cx in (-box, box):
        for cy in (-box, box):
            r = cfg.corner_radius * scale
            px, py = _to_px(np.array([[cx, cy]]), scale, size)[0]
            d.ellipse([px - r, py - r, px + r, py + r], fill=COLOURS["grass"])
    (zx0, zy0), (zx1, zy1) = _to_px(np.array([[-box, -box], [box, box]]), scale, size)
    d.rectangle([zx0, zy1, zx1, zy0], outline=COLOURS["zone"], width=2)
    for k in range(4):
        c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
        rot = np.array([[c, -s], [s, c]])
        d.line(_to_px((rot @ np.array([[0.0, -box], [0.0, -end]]).T).T, scale, size), fill=COLOURS["centre"], width=2)
        for lane_edge in (cfg.lane_width, -cfg.lane_width):
            for y0 in np.arange(box + 2, end, 6.0):
                seg = (rot @ np.array([[lane_edge, -y0], [lane_edge, -y0 - 3]]).T).T
                d.line(_to_px(seg, scale, size), fill=COLOURS["line"], width=1)
    e = env_index
    if lidar_vehicle is not None and st.present[e, lidar_vehicle]:
        observers = np.zeros_like(st.alive)
        observers[e, lidar_vehicle] = True
        dist = env.physics.lidar(st, observers)[e, lidar_vehicle]
        angles = st.heading[e, lidar_vehicle] + np.arange(cfg.lidar_beams) * 2 * np.pi / cfg.lidar_beams
        origin = np.array([st.x[e, lidar_vehicle], st.y[e, lidar_vehicle]])
        for a, r in zip(angles, dist):
            tip = origin + r * np.array([np.cos(a), np.sin(a)])
            d.line(_to_px(np.array([origin, tip]), scale, size), fill=COLOURS["lidar"], width=1)
    in_zone = (np.abs(st.x[e]) <= box) & (np.abs(st.y[e]) <= box)
    for i in np.flatnonzero(st.present[e]):
        colour = COLOURS["in_zone"] if in_zone[i] else COLOURS["driving"]
        if st.halted[e, i]:
            colour = COLOURS["halted"]
        elif crashed is not None and crashed[i]:
            colour = COLOURS["crashed"]
        c, s = np.cos(st.heading[e, i]), np.sin(st.heading[e, i])
        hl, hwv = cfg.vehicle_length / 2, cfg.vehicle_width / 2
        corners = np.array([[hl, hwv], [hl, -hwv], [-hl, -hwv], [-hl, hwv]])
        world = corners @ np.array([[c, s], [-s, c]]) + [st.x[e, i], st.y[e, i]]
        d.polygon(_to_px(world, scale, size), fill=colour, outline=(20, 20, 20))
        nose = np.array([[hl, 0.0], [hl - 1.2, 0.0]]) @ np.array([[c, s], [-s, c]]) + [st.x[e, i], st.y[e, i]]
        d.line(_to_px(nose, scale, size), fill=(255, 255, 255), width=2)
    label = title or f"step {int(env.steps[e])}  alive {int(st.alive[e].sum())}/{cfg.num_vehicles}"
    d.rectangle([0, 0, size, 18], fill=(0, 0, 0))
    d.text((6, 3), label, fill=(255, 255, 255))
    return img


def record_episode(env: IntersectionVecEnv, policy, steps: int, seed: int = 0, png: Path | None = None,
                   gif: Path | None = None, lidar_vehicle: int | None = None, frame_every: int = 2,
                   png_step: int | None = None, progress=None) -> dict[str, float]:
    """Run one episode of env 0 with `policy(env, result) -> actions`, write a GIF and/or a PNG."""
    result = env.reset(seed=seed)
    frames, metrics, crashed = [draw_frame(env, lidar_vehicle=lidar_vehicle)], {}, None
    png_step = steps // 2 if png_step is None else png_step
    for t in range(1, steps + 1):
        result = env.step(policy(env, result))
        crashed = result.events["crash"][0] > 0
        if result.env_done[0]:
            metrics = result.episode_metrics[0]
            break
        frame = None
        if t % frame_every == 0 or t == png_step:
            frame = draw_frame(env, lidar_vehicle=lidar_vehicle, crashed=crashed)
        if frame is not None and t % frame_every == 0:
            frames.append(frame)
        if png is not None and t == png_step:
            frame.save(png)
        if progress is not None:
            progress(t)
    if png is not None and not Path(png).exists():
        frames[-1].save(png)
    if gif is not None:
        frames[0].save(gif, save_all=True, append_images=frames[1:], duration=int(1000 * frame_every
                       / env.config.policy_frequency), loop=0, optimize=False)
    return metrics
