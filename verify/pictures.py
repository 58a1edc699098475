"""Pictures of counterexamples: a decoded trajectory (verify.counterexample.decode_trajectory) as
a PNG strip and an animated GIF, one frame per step, the formula values written under each frame.

    python -m verify.run spec=my.yaml pictures=true      # <report stem>.<spec>[.<subtask>].png/.gif

MiniGrid frames are drawn by the environment's own tile renderer (envs.minigrid.render) from the
decoded state. Fetch frames are MuJoCo's render of the scene (envs.fetch.render) posed at the
decoded grip, finger and block values when an OpenGL backend works (MUJOCO_GL=egl); otherwise a
top-down sketch of table, targets, block and gripper, with the heights written beside it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from envs.minigrid import constants as C
from envs.minigrid import schema as mg

#: frames per row of the PNG strip (a 25-step witness is 4 rows, not one 9000-pixel row)
STRIP_COLUMNS = 8
VIOLATION_RGB = (220, 30, 30)
_FONT_SIZE = 11
_LINE = 14


def _font():
    from PIL import ImageFont

    return ImageFont.load_default(size=_FONT_SIZE)


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "T" if v else "F"
    if isinstance(v, float):
        return f"{v:.3f}"
    if isinstance(v, list):
        return "(" + ",".join(_fmt(x) for x in v) + ")"
    return str(v)


def _wrap(draw, font, words: Sequence[str], width: int) -> list[str]:
    """Greedy line filling by pixel width, so long predicate lists stay inside the frame."""
    lines, cur = [], ""
    for w in words:
        trial = w if not cur else f"{cur}  {w}"
        if cur and draw.textlength(trial, font=font) > width:
            lines.append(cur)
            cur = w
        else:
            cur = trial
    if cur:
        lines.append(cur)
    return lines


def frame_text(cx: dict, t: int, preds: Sequence[str], subtask_names: Sequence[str] = (),
               format_pred=None) -> list[list[str]]:
    """Word groups written under frame t: step and action, formula labels per subtask, predicates.
    Each group starts a new line and wraps on its own."""
    s = cx["steps"][t]
    bad = t in cx.get("violation", {}).get("steps", [])
    head = [f"t={t}", f"action: {s['action']}" if "action" in s else "(last step)", f"goal={_fmt(s['goal'])}"]
    if bad:
        head.append("<- violation")
    groups = [head]
    labels = s.get("labels", {})
    k = 0
    while f"psi_{k}" in labels:
        name = subtask_names[k] if k < len(subtask_names) else f"subtask {k}"
        words = [f"{k} {name}:", f"psi={_fmt(labels[f'psi_{k}'])}"]
        if f"phi_{k}" in labels:
            words.append(f"phi={_fmt(labels[f'phi_{k}'])}")
        if labels.get(f"ticked_{k}"):
            words.append("[ticked]")
        groups.append(words)
        k += 1
    fmt = format_pred or (lambda name, v: _fmt(v))
    groups.append([f"{n}={fmt(n, s['predicates'][n])}" for n in preds if n in s["predicates"]])
    return groups


def _annotate(img: np.ndarray, groups: list[list[str]], bad: bool, width: int, lines: int) -> np.ndarray:
    """The frame centred over a text panel of `lines` lines; a red border marks a violation step."""
    from PIL import Image, ImageDraw

    font = _font()
    h, w = img.shape[:2]
    pad = 4
    canvas = Image.new("RGB", (width, h + 2 * pad + lines * _LINE + pad), (255, 255, 255))
    canvas.paste(Image.fromarray(np.asarray(img, np.uint8)), ((width - w) // 2, pad))
    draw = ImageDraw.Draw(canvas)
    text = [ln for g in groups for ln in _wrap(draw, font, g, width - 2 * pad)][:lines]
    for i, ln in enumerate(text):
        draw.text((pad, h + 2 * pad + i * _LINE), ln, fill=(0, 0, 0), font=font)
    if bad:
        draw.rectangle([0, 0, width - 1, canvas.height - 1], outline=VIOLATION_RGB, width=3)
    return np.asarray(canvas)


# -- MiniGrid --------------------------------------------------------------------------------------

def minigrid_grid(cx: dict, t: int) -> np.ndarray:
    """uint8[n, n, 5] grid of step t in the env's own cell encoding (envs.minigrid.constants)."""
    n = cx["size"]
    st = cx["steps"][t]["state"]
    grid = np.tile(C.EMPTY_CELL, (n, n, 1))
    for x, y in cx["walls"]:
        grid[y, x] = C.WALL_CELL
    if "goal" in st and min(st["goal"]) >= 0:
        gx, gy = st["goal"]
        grid[gy, gx] = C.GOAL_CELL
    colour = {c: i for i, c in enumerate(mg.COLORS)}
    door_state = {s: i for i, s in enumerate(mg.DOOR_STATES)}
    key = st.get("key")
    for b in st.get("boxes", []):
        if b["present"]:
            inside = key is not None and key["in_box"] and list(key["pos"]) == list(b["pos"])
            grid[b["pos"][1], b["pos"][0]] = C.cell(C.BOX, colour[b["color"]], 0, C.KEY if inside else C.EMPTY,
                                                    colour[key["color"]] if inside else 0)
    for d in st["doors"]:
        grid[d["pos"][1], d["pos"][0]] = C.cell(C.DOOR, colour[d["color"]], door_state[d["state"]])
    if key is not None and not key["carried"] and not key["in_box"]:
        grid[key["pos"][1], key["pos"][0]] = C.cell(C.KEY, colour[key["color"]])
    return grid


def minigrid_image(cx: dict, t: int, tile_size: int = 16) -> np.ndarray:
    from envs.minigrid.render import render_grid

    st = cx["steps"][t]["state"]
    img = render_grid(minigrid_grid(cx, t), st["agent_pos"], st["agent_dir"], tile_size)
    key = st.get("key")
    if key is not None and key["carried"]:
        # the tile renderer draws no inventory: a key-coloured bar on top says the agent holds it
        img = img.copy()
        img[: max(2, tile_size // 5)] = C.COLOR_RGB[mg.COLORS.index(key["color"])]
    return img


# -- Fetch -----------------------------------------------------------------------------------------

def _fetch_qpos(p: dict) -> np.ndarray:
    from envs.fetch import model as FM

    q = np.zeros(FM.NQ)
    q[FM.QPOS_BLOCK_POS] = p["block_pos"]
    q[FM.QPOS_BLOCK_QUAT] = (1.0, 0.0, 0.0, 0.0)
    q[FM.QPOS_GRIP] = np.asarray(p["grip_pos"], float) - FM.GRIP_HOME
    q[FM.QPOS_FINGERS] = float(p["finger_width"]) / 2  # the predicate is the sum of the two slides
    return q


_TARGET_RGB = {"green": (40, 170, 60), "yellow": (230, 200, 0)}


def _target_names(task_space: str) -> tuple[str, ...]:
    import envs.fetch  # noqa: F401  (registers the Fetch task spaces)
    from mrbt_jax.schema import get_task_space

    return tuple(get_task_space(task_space).schema.domain("target").values)


def fetch_topdown(cx: dict, t: int, size: int = 240) -> np.ndarray:
    """Top-down sketch (x right, y up) framed on every position of the whole trajectory, so the
    view does not jump between frames; heights z are written in the corner."""
    from PIL import Image, ImageDraw

    pts = [s["predicates"][k] for s in cx["steps"] for k in ("grip_pos", "block_pos")]
    pts += [tp for tp in cx["steps"][0]["predicates"]["target_pos"] if min(tp) > -1]
    xy = np.asarray([q[:2] for q in pts], float)
    lo, hi = xy.min(0) - 0.08, xy.max(0) + 0.08
    span = float(max(hi - lo))
    centre = (lo + hi) / 2

    def px(q):
        u = (np.asarray(q[:2], float) - centre) / span + 0.5
        return float(u[0] * (size - 1)), float((1 - u[1]) * (size - 1))

    p = cx["steps"][t]["predicates"]
    img = Image.new("RGB", (size, size), (205, 185, 150))  # the table
    d = ImageDraw.Draw(img)
    names = _target_names(cx["task_space"])
    for i, tp in enumerate(p["target_pos"]):
        if min(tp) <= -1:
            continue
        x, y = px(tp)
        r = 0.05 / span * size  # the success tolerance per axis
        colour = _TARGET_RGB.get(names[i] if i < len(names) else "", (0, 0, 0))
        d.rectangle([x - r, y - r, x + r, y + r], outline=colour, width=2)
    bx, by = px(p["block_pos"])
    r = 0.025 / span * size
    d.rectangle([bx - r, by - r, bx + r, by + r], fill=(40, 60, 200))  # blue, as in the MJCF scene
    gx, gy = px(p["grip_pos"])
    half = max(2.0, float(p["finger_width"]) / 2 / span * size)
    colour = (20, 20, 120) if p["gripper_closed"] else (90, 90, 230)
    for s in (-1, 1):  # the two fingers, gap along y as in the model
        d.rectangle([gx - 6, gy + s * half - 2, gx + 6, gy + s * half + 2], fill=colour)
    d.line([gx - 4, gy, gx + 4, gy], fill=colour)
    font = _font()
    d.text((4, 4), f"grip z {p['grip_pos'][2]:.3f}  block z {p['block_pos'][2]:.3f}", fill=(0, 0, 0), font=font)
    d.text((4, size - 16), "top-down sketch (no OpenGL)", fill=(60, 60, 60), font=font)
    return np.asarray(img)


def fetch_image(cx: dict, t: int, renderer: str) -> np.ndarray:
    if renderer == "mujoco":
        from envs.fetch.render import render_arrays

        p = cx["steps"][t]["predicates"]
        return render_arrays(_fetch_qpos(p), p["target_pos"], height=240, width=320)
    return fetch_topdown(cx, t)


def fetch_renderer() -> str:
    from envs.fetch.render import renderer_available

    return "mujoco" if renderer_available()[0] else "top-down"


# -- strips and GIFs -------------------------------------------------------------------------------

def frames(cx: dict, preds: Sequence[str] = (), subtask_names: Sequence[str] = (), format_pred=None,
           tile_size: int = 16) -> tuple[list[np.ndarray], str]:
    """(one annotated uint8[h, w, 3] frame per step, all of one size; the renderer used)."""
    n = len(cx["steps"])
    if "size" in cx:  # MiniGrid witnesses carry the grid size
        renderer = "minigrid"
        images = [minigrid_image(cx, t, tile_size) for t in range(n)]
    else:
        renderer = fetch_renderer()
        images = [fetch_image(cx, t, renderer) for t in range(n)]
    width = max(360, max(im.shape[1] for im in images))
    texts = [frame_text(cx, t, preds, subtask_names, format_pred) for t in range(n)]
    from PIL import Image, ImageDraw

    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    font = _font()
    # one panel height for every frame, so strip cells and GIF frames share a size
    lines = max(sum(len(_wrap(probe, font, g, width - 8)) for g in groups) for groups in texts)
    bad = set(cx.get("violation", {}).get("steps", []))
    return [_annotate(images[t], texts[t], t in bad, width, lines) for t in range(n)], renderer


def strip(images: Sequence[np.ndarray], columns: int = STRIP_COLUMNS) -> np.ndarray:
    """Frames left to right, `columns` per row, white where the last row is short."""
    h, w = images[0].shape[:2]
    cols = min(columns, len(images))
    rows = -(-len(images) // cols)
    out = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, im in enumerate(images):
        r, c = divmod(i, cols)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = im
    return out


def write_pictures(cx: dict, stem: str | Path, preds: Sequence[str] = (), subtask_names: Sequence[str] = (),
                   format_pred=None, fps: float = 2.0, columns: int = STRIP_COLUMNS) -> dict:
    """Write <stem>.png (the strip) and <stem>.gif (one frame per step); returns their paths, the
    frame count, the frame size and the renderer."""
    import imageio.v2 as imageio

    images, renderer = frames(cx, preds, subtask_names, format_pred)
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    png, gif = stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".gif")
    imageio.imwrite(png, strip(images, columns))
    imageio.mimsave(gif, images, duration=1000.0 / fps, loop=0)
    h, w = images[0].shape[:2]
    return {"png": str(png), "gif": str(gif), "frames": len(images), "frame_size": [w, h], "renderer": renderer}


def _shown_predicates(report, subtask: int | None) -> list[str]:
    """The predicates the failed check's formulas read (and the goal's), in schema order, plus the
    pose predicates every frame shows."""
    from mrbt_jax.logic import ir, parse_formula
    from mrbt_jax.schema import get_task_space

    space = get_task_space(report.task_space)
    subs = report.subtasks if subtask is None else [report.subtasks[subtask]]
    names = {"agent_pos", "grip_pos", "block_pos", "finger_width", "block_held"}
    for text in [space.goal] + [s[k] for s in subs for k in ("completion", "proximity") if s.get(k)]:
        names |= ir.predicates_used(parse_formula(text, space).expr)
    return [p.name for p in space.schema.predicates if p.name in names]


def report_pictures(report, stem: str | Path) -> list[dict]:
    """Pictures of every failed check's counterexample, at <stem>.<spec>[.<subtask>].png / .gif;
    each written entry is also put in its counterexample under "pictures" (the report's JSON then
    names its files)."""
    from mrbt_jax.schema import get_task_space
    from verify.counterexample import _fmt_pred

    stem = Path(stem)
    space = get_task_space(report.task_space)
    names = [s["name"] for s in report.subtasks]
    written = []
    for r in report.failures:
        if not r.counterexample or not r.counterexample.get("steps"):
            continue  # an existential check that found too few solutions has no single witness
        tag = r.spec if r.subtask is None else f"{r.spec}.{r.subtask}"
        entry = write_pictures(r.counterexample, stem.with_name(f"{stem.name}.{tag}"),
                               _shown_predicates(report, r.subtask), names,
                               format_pred=lambda n, v: _fmt_pred(space, n, v))
        r.counterexample["pictures"] = entry
        written.append({"spec": r.spec, "subtask": r.subtask, **entry})
    return written
