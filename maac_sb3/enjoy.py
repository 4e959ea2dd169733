"""``python -m maac_sb3.enjoy``: watch a saved model live, or record an episode as a GIF.

    python -m maac_sb3.enjoy --algo maac -f logs --env ForagingSemiClustered-v0            # a window (pygame)
    python -m maac_sb3.enjoy --algo ddsa -f logs --env ForagingClustered-v0 --gif ddsa.gif --max-steps 300

The model is found as by ``maac_sb3.evaluate`` (``--exp-id``, ``--model``, ``--load-best``, ...); the world is
the training run's with ``--max-steps`` (default 1000). ``--gif`` renders off-screen (``rgb_array``) and
writes every ``--every``-th frame; without it a window opens (needs a display and ``pip install
"maac-sb3[render]"``).
"""

from __future__ import annotations

import argparse

import numpy as np

from maac_sb3.common.evaluation import seed_worlds
from maac_sb3.common.vec_env import ForagingVecEnv
from maac_sb3.evaluate import DEFAULT_SEED, parse_env_kwargs, world_change
from maac_sb3.harness import (NAMES, check_env_id, check_model_fits, evaluation_env_kwargs, find_model,
                              load_for_predict, trained_world, user_errors)
from mpe_foraging.lookup import config_for


def record(model, env: ForagingVecEnv, seed: int, every: int = 1, on_frame=None) -> tuple[list[np.ndarray], dict]:
    """Run one episode; returns the frames (every ``every``-th step, rgb_array) and the final info."""
    seed_worlds(env, [seed])
    obs = env.reset()
    frames, state, start, info = [], None, np.ones(1, bool), {}
    for t in range(env.config.max_steps):
        if t % every == 0:
            frame = env.get_images()[0] if env.render_mode == "rgb_array" else None
            if frame is not None:
                frames.append(frame)
            if on_frame is not None:
                on_frame(t)
        actions, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        obs, _, dones, infos = env.step(actions)
        start, info = dones, infos[0]
        if dones[0]:
            break
    return frames, info


def write_gif(path: str, frames: list[np.ndarray], fps: int) -> None:
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def main(argv: list[str] | None = None) -> None:
    import maac_sb3  # noqa: F401

    p = argparse.ArgumentParser(prog="python -m maac_sb3.enjoy", description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=NAMES, required=True)
    p.add_argument("-f", "--folder", default="logs")
    p.add_argument("--env", default="ForagingSemiClustered-v0")
    p.add_argument("--exp-id", type=int, default=0)
    p.add_argument("--model")
    p.add_argument("--load-best", action="store_true")
    p.add_argument("--load-checkpoint")
    p.add_argument("--load-last-checkpoint", action="store_true")
    p.add_argument("--max-steps", type=int, default=1000)
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.add_argument("--env-kwargs", nargs="+", metavar="KEY:VALUE")
    p.add_argument("--gif", help="write the episode to this GIF instead of opening a window")
    p.add_argument("--every", type=int, default=2, help="keep every n-th frame in the GIF (default 2)")
    p.add_argument("--fps", type=int, default=20)
    p.add_argument("--size", type=int, default=400, help="frame size in pixels")
    args = p.parse_args(argv)
    try:
        env_id = check_env_id(args.env)
        path, run_dir = find_model(args.algo, args.folder, env_id, args.exp_id, args.load_best,
                                   args.load_checkpoint, args.load_last_checkpoint, args.model)
        kwargs = evaluation_env_kwargs(args.algo, run_dir, env_id, parse_env_kwargs(args.env_kwargs),
                                       args.max_steps, path)
        model = load_for_predict(args.algo, path)
        world = config_for(env_id, **kwargs)
        print(f"{args.algo} ({path}): in {world.n_resources} resources, {world.max_steps} steps, "
              f"{world_change(trained_world(run_dir, env_id, path), world)}")
        if args.gif:
            env = ForagingVecEnv(1, env_id, render_mode="rgb_array", render_size=args.size, **kwargs)
            check_model_fits(args.algo, model, env)
    except user_errors() as err:
        raise SystemExit(f"maac_sb3.enjoy: error: {err}") from None
    if args.gif:
        frames, info = record(model, env, args.seed, every=max(1, args.every))
        write_gif(args.gif, frames, args.fps)
        print(f"wrote {args.gif}: {len(frames)} frames; collected {info.get('collected')} in "
              f"{info.get('step')} steps")
        return
    import gymnasium as gym

    try:  # the window opens at the first reset
        env = gym.make(f"mpe_foraging:{env_id}", render_mode="human", render_size=args.size, **kwargs)
        obs, _ = env.reset(seed=args.seed)
    except Exception as err:  # no display, no pygame: say so instead of a deep traceback
        raise SystemExit(f"maac_sb3.enjoy: error: cannot open a window ({err}); record a GIF with --gif "
                         "out.gif instead") from None
    state, start = None, np.ones(1, bool)
    for _ in range(args.max_steps):
        actions, state = model.predict(obs[None], state=state, episode_start=start, deterministic=True)
        obs, _, terminated, truncated, info = env.step(actions[0])
        start = np.array([terminated or truncated])
        if terminated or truncated:
            break
    print(f"collected {info.get('collected')} in {info.get('step')} steps")
    env.close()


if __name__ == "__main__":
    main()
