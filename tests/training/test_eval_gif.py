"""The evaluation GIF shows the tree beside the env: per frame the leaf states, the ticked leaves,
the active leaf (whose mask applies), the step's reward and the allowed actions (DoorKey-5x5)."""

import jax
import numpy as np
import pytest
from PIL import Image

import envs
from experiments import evaluate
from mrbt_jax import ppo
from mrbt_jax.autoreset import AutoReset
from mrbt_jax.spec_files import load_spec_for
from mrbt_jax.tree import build_template
from mrbt_jax.tree.picture import layout
from mrbt_jax.wrappers import MRBTWrapper

SEED = 3


@pytest.fixture(scope="module")
def env():
    base = envs.make("doorkey", size=5)
    spec, _ = load_spec_for(None, base.task_space.name)  # the shipped DoorKey spec, re-targeted at 5x5
    return AutoReset(MRBTWrapper(base, spec, "mrbt"))


def expert_actor(env, key):
    """The breadth-first expert's plan from the reset episode_frames makes with `key`."""
    from verify.demonstrations import expert_plan

    _, k0 = jax.random.split(key)
    _, state = jax.jit(env.reset)(k0, env.default_params)
    plan = list(expert_plan(env.env.env, state.env_state))
    return plan, (lambda obs, k: plan.pop(0))


def test_frames_show_the_tree_and_it_follows_the_active_subtask(env):
    key = jax.random.key(SEED)
    plan, act = expert_actor(env, key)
    n = len(plan)
    frames, success, actives = evaluate.episode_frames(env, act, env.default_params, key, max_steps=50)
    assert success and len(frames) == n + 1 == len(actives)
    assert len({f.shape for f in frames}) == 1
    env_w = frames[0].shape[1] - 380  # the panel (380 px wide) sits beside the grid
    assert env_w >= 16 * 5 and env_w % (16 * 5) == 0  # the 5x5 grid at 16 px a tile, scaled up whole

    tree = env.env.reactive_tree
    # the picture's leaf order is the compiled tree's (the panel indexes one by the other)
    assert [it["node"].name for it in layout(build_template(env.env.spec.subtasks)) if it["leaf"] is not None] \
        == list(tree.leaf_names)
    names = [tree.leaf_names[a] for a in actives]
    # the expert works through all three subtasks; the last frame has every subtask done
    for sub in ("acquire key", "open door", "reach goal"):
        assert any(nm.startswith(sub) for nm in names), (sub, names)
    panels = [f[:, env_w:] for f in frames]
    changes = [t for t in range(1, len(actives)) if actives[t] != actives[t - 1]]
    assert changes
    for t in changes:
        assert not np.array_equal(panels[t], panels[t - 1])


def test_write_gif_with_an_untrained_policy(env, tmp_path):
    cfg = ppo.PPOConfig(num_envs=4, num_steps=16, total_steps=64, minibatch_size=32, window=64)
    trainer = ppo.make_trainer(cfg, env)
    rs = jax.jit(trainer.init)(jax.random.key(0))
    path = tmp_path / "eval.gif"
    ok, length = evaluate.write_gif(path, env, trainer, rs.params, env.default_params, jax.random.key(1),
                                    max_steps=12, greedy=False)
    im = Image.open(path)
    assert im.n_frames == length + 1 and 1 <= length <= 12
    assert im.size[0] > 16 * 5 + 300
    assert abs(im.info["duration"] - 125) <= 10  # 8 frames per second (GIF keeps centiseconds)
