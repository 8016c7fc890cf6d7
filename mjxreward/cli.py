"""The ``mjxreward`` command line (tyro): train, eval, experiment, render, bench.

Examples::

    mjxreward train --scene A --reward sa --algo ppo --seeds 4 --timesteps 2000000
    mjxreward train --resume runs/quickstart          # continue a killed run
    mjxreward eval runs/quickstart --episodes 200
    mjxreward experiment table5 --scale smoke --out runs/table5
    mjxreward render runs/quickstart --out runs/quickstart/rollout.mp4
    mjxreward bench rewards

``--help`` on each subcommand lists every option with its default.
"""

from __future__ import annotations

import json
import pathlib
import sys
from typing import Annotated, Literal, Optional

import tyro

from mjxreward.training import TrainConfig


def _parse_overrides(items: tuple[str, ...], what: str) -> dict:
    """``("sequence_length=7", "danger_radius=0.04")`` -> dict, values read as JSON."""
    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"bad {what} {item!r}: write NAME=VALUE, e.g. sequence_length=7")
        key, value = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def train(
    config: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes],
    out: pathlib.Path = pathlib.Path("runs/latest"),
    resume: Optional[pathlib.Path] = None,
    reward_param: tuple[str, ...] = (),
    env_param: tuple[str, ...] = (),
    quiet: bool = False,
) -> None:
    """Train a policy; seeds are vmapped into one compiled program.

    Args:
      config: the training configuration (scene, reward, algorithm, seeds, budget, ...).
      out: run directory (config.json, metrics.jsonl, TensorBoard events, checkpoints,
        learning_curve.png).
      resume: a run directory to continue from its latest checkpoint, with the config it
        was started with (other options are ignored).
      reward_param: reward-parameter overrides, NAME=VALUE (e.g. sequence_length=7).
      env_param: environment overrides, NAME=VALUE (e.g. control_dt=0.04).
      quiet: no progress output.
    """
    from mjxreward import training

    if resume is not None:
        cfg, _ = training._read_run_config(resume)
        result = training.train(cfg, run_dir=resume, resume=True, verbose=not quiet)
        run_dir = resume
    else:
        cfg = config
        if reward_param or env_param:
            cfg = cfg.replace(
                reward_overrides={**cfg.reward_overrides,
                                  **_parse_overrides(reward_param, "--reward-param")},
                env_overrides={**cfg.env_overrides, **_parse_overrides(env_param, "--env-param")},
            )
        result = training.train(cfg, run_dir=out, verbose=not quiet)
        run_dir = out
    summary = {"run_dir": str(run_dir), "env_steps": result.env_steps,
               "interrupted": result.interrupted,
               "final": [{k: v for k, v in m.items() if not k.startswith("reward_")}
                         for m in result.metrics]}
    print(json.dumps(summary, default=float))


def eval(  # noqa: A001 - the subcommand's name
    run_dir: tyro.conf.Positional[pathlib.Path],
    episodes: int = 100,
    seed_index: int = 0,
    seed: int = 12345,
) -> None:
    """Evaluate a trained run's policy deterministically and print the metrics as JSON.

    Args:
      run_dir: the training run directory.
      episodes: number of evaluation episodes (fresh random starts).
      seed_index: which of the run's seeds to evaluate.
      seed: RNG seed of the evaluation episodes.
    """
    from mjxreward import training

    metrics = training.evaluate(run_dir, episodes=episodes, seed=seed, seed_index=seed_index)
    print(json.dumps({k: float(v) for k, v in metrics.items() if k != "per_episode"}, indent=2))


def experiment(
    name: tyro.conf.Positional[str],
    scale: Literal["smoke", "default", "paper"] = "smoke",
    out: Optional[pathlib.Path] = None,
    workers: int = 1,
    publish: Optional[pathlib.Path] = None,
) -> None:
    """Run one of the paper's experiments (train/experiments/NAME.toml) and write report.md.

    Args:
      name: table2, table3, table4 or table5 (or a path to a spec .toml).
      scale: smoke (CI, minutes), default (a 2-core CPU, see each spec), paper (30 seeds).
      out: output directory (default runs/NAME-SCALE); rerunning resumes unfinished cells.
      workers: cells trained at a time, one process each (2 on a 2-core CPU: ~1.7x faster).
      publish: also copy report.md, curves.csv, provenance.json and the figures here
        (e.g. results/table5).
    """
    from mjxreward import experiments

    spec = experiments.load_spec(name)
    report = experiments.run_experiment(spec, scale, out or pathlib.Path(f"runs/{spec.name}-{scale}"),
                                        workers=workers)
    print(f"report: {report}")
    if publish is not None:
        experiments.publish(report.parent, publish)
        print(f"published: {publish}")


def render(
    run_dir: tyro.conf.Positional[pathlib.Path],
    out: Optional[pathlib.Path] = None,
    episodes: int = 1,
    seed_index: int = 0,
    width: int = 480,
    height: int = 360,
) -> None:
    """Render evaluation episodes of a trained policy to MP4 (and GIF with --out x.gif).

    Args:
      run_dir: the training run directory.
      out: video path (.mp4 or .gif; default RUN_DIR/rollout.mp4).
      episodes: episodes to render, one after the other.
      seed_index: which of the run's seeds.
      width: frame width in pixels.
      height: frame height in pixels.
    """
    from mjxreward import rendering as render_lib

    path = render_lib.render_run(run_dir, out or run_dir / "rollout.mp4", episodes=episodes,
                                 seed_index=seed_index, width=width, height=height)
    print(f"video: {path}")


def bench(suite: tyro.conf.Positional[Literal["rewards", "env", "train", "all"]] = "all",
          args: tuple[str, ...] = ()) -> None:
    """Print benchmark figures (see mjxreward/bench.py).

    Args:
      suite: which benchmark.
      args: extra options passed to the suite (e.g. --args --quick).
    """
    from mjxreward import bench as bench_lib

    bench_lib.main([suite, *args])


COMMANDS = {"train": train, "eval": eval, "experiment": experiment, "render": render,
            "bench": bench}


#: Short spellings accepted on the command line.
ALIASES = {"--algo": "--algorithm"}


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``mjxreward`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    args = ["".join((ALIASES.get(head, head), sep, value))
            for head, sep, value in (a.partition("=") for a in args)]
    tyro.extras.subcommand_cli_from_dict(
        COMMANDS, args=args,
        description=__doc__.split("\n\n")[0],
    )


if __name__ == "__main__":
    main()
