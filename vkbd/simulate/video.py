"""Render a phrase being typed (`vkbd simulate --video out.mp4`), offscreen and headless.

Two panels: the left hand (the agent on the mirrored keyboard, image flipped back) and the right hand.
Only one arm moves at a time, as in the bimanual composite; a key lights up for 150 ms when hit.
Uses MuJoCo's offscreen renderer; set MUJOCO_GL=egl (the Makefile does) or osmesa on a headless machine.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from vkbd.errors import VkbdError
from vkbd.layout.schema import Layout, mirror_layout
from vkbd.files import atomic_path
from vkbd.policy.io import LoadedPolicy

WIDTH, HEIGHT = 320, 240
FPS = 50  # one frame per control step (20 ms)
HIGHLIGHT_S = 0.15


def render_phrase(layout: Layout, policy: LoadedPolicy, phrase: str, path: str | Path, seed: int = 0,
                  hands: int = 2, max_seconds: float = 60.0) -> Path:
    """The policy typing `phrase` in its own condition; each hand's lead-in press (`engine.LEAD_IN`) is
    made before the first frame."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import imageio.v2 as imageio
    import mujoco

    from vkbd.env.core import TypingBatch
    from vkbd.env.stimuli import JobQueue
    from vkbd.simulate.engine import LEAD_IN, _fixed_curriculum, lead_in_keys, policy_task
    from vkbd.simulate.hands import LEFT, RIGHT, plan_jobs

    task = policy_task(policy)
    plan = plan_jobs(layout, phrase, hands)
    sims, renderers = {}, {}
    for hand, lay in ((LEFT, mirror_layout(layout)), (RIGHT, layout)):
        if hand == LEFT and hands == 1:
            continue
        job = plan.jobs.get(hand)
        keys = [np.concatenate([lead_in_keys(lay), job.keys])] if job else []
        b = TypingBatch(lay, policy.condition, 1, task, JobQueue(keys), _fixed_curriculum(0.0),
                        seed=seed, arm=policy.arm())
        if job:
            b.begin_phrase(0)
        else:
            b.reset_arm(0)
        sims[hand] = b
        try:
            renderers[hand] = mujoco.Renderer(b.model, HEIGHT, WIDTH)
        except Exception as exc:  # no GL context: say how to get one
            raise VkbdError(f"--video: cannot create an offscreen renderer ({exc}); install libegl1 libegl-mesa0 "
                            "libgl1-mesa-dri and set MUJOCO_GL=egl") from None
    gen = torch.Generator().manual_seed(seed)
    for b in sims.values():  # the lead-in presses, not filmed
        for _ in range(LEAD_IN * (b.max_steps + 1)):
            if b.state[0].sequence is None or b.state[0].finished or b.state[0].pos >= LEAD_IN:
                break
            b.step(policy.actor.act(torch.from_numpy(b.observe_all()), generator=gen).numpy())
    base_rgba = {h: b.model.geom_rgba.copy() for h, b in sims.items()}
    lit: dict[str, dict[int, int]] = {h: {} for h in sims}  # geom id -> frames left
    frames = []
    highlight = int(HIGHLIGHT_S * FPS)

    def frame():
        panels = []
        for h in (LEFT, RIGHT):
            if h not in sims:
                continue
            b, r = sims[h], renderers[h]
            b.model.geom_rgba[:] = base_rgba[h]
            for g, left in list(lit[h].items()):
                b.model.geom_rgba[g] = [1.0, 0.8, 0.1, 1.0]
                lit[h][g] = left - 1
                if left <= 1:
                    del lit[h][g]
            r.update_scene(b.datas[0], camera="overview")
            img = r.render()
            panels.append(np.fliplr(img) if h == LEFT else img)
        return np.concatenate(panels, axis=1)

    frames.append(frame())
    for hand in plan.hands:
        b = sims[hand]
        if b.state[0].finished or b.state[0].sequence is None:
            continue
        serial = b.state[0].serial
        for _ in range(b.max_steps + 1):
            obs = torch.from_numpy(b.observe_all())
            _, term, trunc, infos, hits = b.step(policy.actor.act(obs, generator=gen).numpy())
            for h in hits:
                g = int(np.flatnonzero(b.index.geom_key == h.key)[0])
                lit[hand][g] = highlight
            frames.append(frame())
            if term[0] or trunc[0] or b.state[0].serial != serial or len(frames) > max_seconds * FPS:
                break
    for _ in range(highlight):
        frames.append(frame())
    for r in renderers.values():
        r.close()
    path = Path(path)
    with atomic_path(path) as tmp:
        with imageio.get_writer(tmp, format="FFMPEG", fps=FPS, codec="libx264", quality=7,
                                macro_block_size=16) as w:
            for f in frames:
                w.append_data(f)
    return path
