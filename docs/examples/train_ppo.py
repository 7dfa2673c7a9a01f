"""Train Stable-Baselines3 PPO on a ToolAnalogy task and plot its learning curve.

The policy acts through the env's own action space (TCP deltas and a gripper command) and
learns from the env's dense reward, the sum of ``info["reward_terms"]`` (documented in each
env's docstring and docs/rl.md). Everything is written to ``--out``:

* ``episodes.csv``: every finished training episode (env step at its end, return, length,
  success at its last step), appended as training goes, so a resumed run continues it;
* ``random.json``: the return and success rate of a uniformly random policy, measured on the
  same envs before training (the dashed level in the plot);
* ``model.zip``, ``vecnormalize.pkl``: a checkpoint every ``--checkpoint-every`` env steps
  (``--resume`` continues from it);
* ``learning_curve.png``: success rate and return against env steps, redrawn at every
  checkpoint; ``eval.json``: the final policy's deterministic return, success rate and
  reward terms (``--eval-only`` evaluates a checkpoint again).

Example (the committed run, stopped at 113,552 env steps without a success; docs/rl.md):
    nice -n 10 python docs/examples/train_ppo.py --task pull --start tool_in_hand \\
        --envs 4 --steps 2000000 --max-hours 1.85 --out runs/ppo_pull

Quick check (a few seconds): ``python docs/examples/train_ppo.py --steps 512 --envs 2
--n-steps 128 --random-episodes 2 --eval-episodes 1 --out /tmp/ppo``.
"""

from __future__ import annotations

import argparse
import csv
import json
import pathlib
import time

import numpy as np

import toolanalogy_envs as te


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--task", default="pull", help="task name or env id")
    parser.add_argument("--start", default="tool_in_hand",
                        help="start mode: default, or tool_in_hand (Panda tasks)")
    parser.add_argument("--tool", default=None,
                        help="a tool name, a set name (zoo, library, variants) or a comma list; "
                             "default: the task's source tool")
    parser.add_argument("--tool-points", type=int, default=0,
                        help="tool-geometry points appended to the observation (0: none)")
    parser.add_argument("--max-episode-steps", type=int, default=None,
                        help="time limit per episode (default: the env's, 250 for pull)")
    parser.add_argument("--envs", type=int, default=4, help="parallel envs")
    parser.add_argument("--vec", choices=("subproc", "dummy"), default="subproc",
                        help="SB3 vector env: one process per env, or all in this one")
    parser.add_argument("--steps", type=int, default=1_000_000, help="total env steps")
    parser.add_argument("--max-hours", type=float, default=None,
                        help="stop (and checkpoint) after this much wall time")
    parser.add_argument("--n-steps", type=int, default=512, help="PPO rollout length per env")
    parser.add_argument("--batch-size", type=int, default=256, help="PPO minibatch size")
    parser.add_argument("--epochs", type=int, default=10, help="PPO epochs per update")
    parser.add_argument("--lr", type=float, default=3e-4, help="learning rate")
    parser.add_argument("--gamma", type=float, default=0.99, help="discount")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs and the policy")
    parser.add_argument("--checkpoint-every", type=int, default=50_000,
                        help="env steps between checkpoints (and plot updates)")
    parser.add_argument("--random-episodes", type=int, default=16,
                        help="episodes of the random policy measured before training")
    parser.add_argument("--eval-episodes", type=int, default=16,
                        help="deterministic episodes of the final policy")
    parser.add_argument("--window", type=int, default=100,
                        help="episodes in the plot's moving average")
    parser.add_argument("--out", type=pathlib.Path, required=True, help="output folder")
    parser.add_argument("--resume", action="store_true", help="continue from --out's checkpoint")
    parser.add_argument("--eval-only", action="store_true",
                        help="only evaluate --out's checkpoint (writes eval.json)")
    return parser.parse_args(argv)


def env_kwargs(args: argparse.Namespace) -> dict:
    kwargs: dict = {"start": args.start, "tool_points": args.tool_points}
    if args.max_episode_steps:
        kwargs["max_episode_steps"] = args.max_episode_steps
    if args.tool:
        kwargs["tool"] = args.tool.split(",") if "," in args.tool else args.tool
    return kwargs


def make_envs(args: argparse.Namespace, seed: int):
    """SB3 vector env of ``args.envs`` monitored envs (sub-env i seeded with seed + i)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    cls = SubprocVecEnv if args.vec == "subproc" and args.envs > 1 else DummyVecEnv
    env_id = f"toolanalogy_envs:{te.registration.task_spec(args.task).env_id}"  # imports it
    return make_vec_env(env_id, n_envs=args.envs,
                        seed=seed, env_kwargs=env_kwargs(args), vec_env_cls=cls,
                        monitor_kwargs={"info_keywords": ("is_success",)})


def run_episodes(venv, n: int, policy) -> dict:
    """Over ``n`` episodes of ``policy(obs) -> actions``: mean return, success rate, and each
    reward term's mean sum per episode (what the return is made of)."""
    returns, successes, terms = [], [], []
    running = [{} for _ in range(venv.num_envs)]
    obs = venv.reset()
    while len(returns) < n:
        obs, _, dones, infos = venv.step(policy(obs))
        for i, (done, info) in enumerate(zip(dones, infos, strict=True)):
            for key, value in info.get("reward_terms", {}).items():
                running[i][key] = running[i].get(key, 0.0) + float(value)
            if done and "episode" in info:
                returns.append(float(info["episode"]["r"]))
                successes.append(bool(info.get("is_success", False)))
                terms.append(running[i])
                running[i] = {}
    keys = sorted({k for t in terms for k in t})
    return {"episodes": len(returns), "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns)), "success_rate": float(np.mean(successes)),
            "reward_terms": {k: float(np.mean([t.get(k, 0.0) for t in terms])) for k in keys}}


def plot_curve(out: pathlib.Path, window: int, title: str) -> pathlib.Path | None:
    """Draw ``learning_curve.png`` from ``episodes.csv`` and ``random.json``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = out / "episodes.csv"
    if not path.exists():
        return None
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if len(rows) == 0:
        return None
    steps, returns, success = rows[:, 0], rows[:, 1], rows[:, 3]
    k = max(1, min(window, len(rows)))
    kernel = np.ones(k) / k
    smooth_steps = steps[k - 1:]
    random = json.loads((out / "random.json").read_text()) if (out / "random.json").exists() \
        else None
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, values, label, key in ((axes[0], success, "success rate", "success_rate"),
                                   (axes[1], returns, "episode return", "return_mean")):
        ax.plot(steps, values, ".", alpha=0.15, color="tab:blue", markersize=3)
        ax.plot(smooth_steps, np.convolve(values, kernel, mode="valid"), color="tab:blue",
                label=f"PPO (mean of {k} episodes)")
        if random is not None:
            ax.axhline(random[key], color="tab:red", linestyle="--",
                       label=f"random policy ({random['episodes']} episodes)")
        ax.set_xlabel("env steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_ylim(-0.05, 1.05)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    png = out / "learning_curve.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def evaluate(model, venv, episodes: int, out: pathlib.Path) -> dict:
    """The policy's deterministic actions over ``episodes`` episodes; writes ``eval.json``."""
    venv.training = False  # freeze the observation statistics
    venv.norm_reward = False
    level = run_episodes(venv, episodes, lambda obs: model.predict(obs, deterministic=True)[0])
    level["env_steps"] = int(model.num_timesteps)
    (out / "eval.json").write_text(json.dumps(level, indent=1))
    print(f"final policy (deterministic): {level}", flush=True)
    return level


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)  # the envs need the cores; the network is small
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    env_id = te.registration.task_spec(args.task).env_id
    title = (f"PPO on {env_id}, start={args.start}, tool={args.tool or 'source'}, "
             f"{args.envs} envs, seed {args.seed}")
    checkpoint = out / "model.zip"
    if args.eval_only:  # on seeds training never reset with
        venv = VecNormalize.load(str(out / "vecnormalize.pkl"),
                                 make_envs(args, seed=args.seed + 20_000))
        evaluate(PPO.load(str(checkpoint), env=venv, device="cpu"), venv, args.eval_episodes,
                 out)
        venv.close()
        return
    (out / "command.json").write_text(json.dumps(vars(args), default=str, indent=1))

    if not (out / "random.json").exists() and args.random_episodes > 0:
        venv = make_envs(args, seed=args.seed + 10_000)
        space = venv.action_space
        rng = np.random.default_rng(args.seed)
        level = run_episodes(venv, args.random_episodes, lambda obs: rng.uniform(
            space.low, space.high, size=(venv.num_envs, *space.shape)).astype(np.float32))
        venv.close()
        (out / "random.json").write_text(json.dumps(level, indent=1))
        print(f"random policy: {level}", flush=True)

    venv = make_envs(args, seed=args.seed)
    if args.resume and checkpoint.exists():
        venv = VecNormalize.load(str(out / "vecnormalize.pkl"), venv)
        model = PPO.load(str(checkpoint), env=venv, device="cpu")
        print(f"resumed at {model.num_timesteps} env steps", flush=True)
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0,
                            gamma=args.gamma)
        model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=args.batch_size,
                    n_epochs=args.epochs, learning_rate=args.lr, gamma=args.gamma,
                    gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, seed=args.seed,
                    policy_kwargs={"net_arch": [256, 256], "log_std_init": -0.5},
                    device="cpu", verbose=0)
        with open(out / "episodes.csv", "w", newline="") as f:
            csv.writer(f).writerow(["env_step", "return", "length", "success"])

    class Progress(BaseCallback):
        """Logs finished episodes, checkpoints, redraws the plot, stops at the time limit."""

        def __init__(self) -> None:
            super().__init__()
            self.t0 = time.time()
            self.next_checkpoint = model.num_timesteps + args.checkpoint_every

        def save(self) -> None:
            self.model.save(str(checkpoint))
            venv.save(str(out / "vecnormalize.pkl"))
            plot_curve(out, args.window, title)

        def _on_step(self) -> bool:
            rows = [(self.num_timesteps, info["episode"]["r"], info["episode"]["l"],
                     int(bool(info.get("is_success", False))))
                    for info in self.locals["infos"] if "episode" in info]
            if rows:
                with open(out / "episodes.csv", "a", newline="") as f:
                    csv.writer(f).writerows(rows)
            if self.num_timesteps >= self.next_checkpoint:
                self.next_checkpoint += args.checkpoint_every
                self.save()
                hours = (time.time() - self.t0) / 3600
                print(f"{self.num_timesteps} env steps, {hours:.2f} h", flush=True)
            if args.max_hours is not None and time.time() - self.t0 > args.max_hours * 3600:
                print("time limit reached", flush=True)
                return False
            return True

    callback = Progress()
    remaining = max(0, args.steps - model.num_timesteps)
    t0 = time.time()
    if remaining:
        model.learn(total_timesteps=remaining, callback=callback, reset_num_timesteps=False)
    callback.save()
    elapsed = time.time() - t0
    print(f"trained to {model.num_timesteps} env steps in {elapsed / 60:.1f} min", flush=True)

    if args.eval_episodes > 0:
        evaluate(model, venv, args.eval_episodes, out)
    venv.close()
    png = out / "learning_curve.png"  # drawn by the last save
    print(f"curve: {png if png.exists() else 'none (no episode finished)'}")


if __name__ == "__main__":
    main()
