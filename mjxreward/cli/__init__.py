"""The mjxreward command line (tyro): train, eval, experiment, render, bench, analyze.

The commands are here; how their arguments are read (the train options of the chosen
agent, the one-line refusals) is :mod:`mjxreward.cli.options`.

``mjxreward --help`` lists the subcommands; ``--help`` on each lists every option with its
default (the README's "Using it" has examples).
"""

from __future__ import annotations

import json
import os
import pathlib
import sys
from typing import Annotated, Literal, Optional

import tyro

from mjxreward import bench as bench_registry
from mjxreward.cli.options import (ALIASES, MULTI_FLAGS, CliTrainConfig, ConfigError, UsageError,
                                   check_agent_options, check_choices, chosen_algorithm,
                                   cli_train_config, merge_repeated, parse_overrides,
                                   parse_pairs, parse_value, train_command)
from mjxreward.evidence.analyses import ANALYSES


def train(
    config: Annotated[CliTrainConfig, tyro.conf.OmitArgPrefixes],
    out: pathlib.Path = pathlib.Path("runs/latest"),
    resume: Optional[pathlib.Path] = None,
    reward_param: tuple[str, ...] = (),
    env_param: tuple[str, ...] = (),
    population: tuple[str, ...] = (),
    preset: Optional[str] = None,
    quiet: bool = False,
) -> None:
    """Train a policy; seeds are vmapped into one compiled program.

    The chosen --algorithm's own settings are listed under "config.agent options"
    (mjxreward train --algorithm ddpg --help lists DDPG's; without --algorithm, PPO's).

    Args:
      config: the training configuration (scene, reward, algorithm, seeds, budget, ...).
      out: run directory (config.json, metrics.jsonl, TensorBoard events, checkpoints,
        learning_curve.png).
      resume: a run directory to continue from its latest checkpoint, with the config it
        was started with (other options are ignored).
      reward_param: reward-parameter overrides, NAME=VALUE (e.g. sequence_length=7).
      env_param: environment overrides, NAME=VALUE (e.g. control_dt=0.04).
      population: PPO/A2C settings to train side by side in the same program,
        NAME=[values], repeatable (e.g. learning_rate=[3e-4,1e-3] entropy_cost=[0,0.01]:
        4 members, each on --seeds seeds); NAME is learning_rate, entropy_cost,
        clipping_epsilon, discounting or gae_lambda.
      preset: start from a named configuration (mjxreward.runner.presets, e.g.
        dependable-B); the other options given override its values.
      quiet: no progress output.
    """
    del preset  # expanded into the options above before parsing (presets.expand_preset)
    from mjxreward import runner
    from mjxreward.evidence.anatomy import train_table

    if resume is not None:
        _need_run_dir(resume, "--resume ")
        cfg, _ = runner.rundir.read_run_config(resume)
        result = runner.train(cfg, run_dir=resume, resume=True, verbose=not quiet)
        run_dir = resume
    else:
        cfg = config.plain() if isinstance(config, CliTrainConfig) else config
        if reward_param or env_param or population:
            pop = dict(parse_pairs(population, "--population", "learning_rate=[3e-4,1e-3]"))
            cfg = cfg.replace(
                reward_overrides={**cfg.reward_overrides,
                                  **parse_overrides(reward_param, "--reward-param")},
                env_overrides={**cfg.env_overrides, **parse_overrides(env_param, "--env-param")},
                **({"population": pop} if pop else {}),
            )
        result = runner.train(cfg, run_dir=out, verbose=not quiet)
        run_dir = out
    summary = {"run_dir": str(run_dir), "env_steps": result.env_steps, "interrupted": result.interrupted,
               "final": [{k: v for k, v in m.items() if not k.startswith("reward_")} for m in result.metrics]}
    (run_dir / "summary.json").write_text(json.dumps(summary, default=float, indent=1) + "\n")
    print(train_table(run_dir, cfg))
    print(f"run directory:  {run_dir}\nlearning curve: {run_dir / 'learning_curve.png'}\n"
          f"summary:        {run_dir / 'summary.json'}")


def _need_run_dir(run_dir: pathlib.Path, flag: str = "") -> None:
    if not (run_dir / "config.json").exists():
        raise UsageError(f"{flag}{str(run_dir)!r} is not a run directory (it has no "
                         "config.json); give the --out of an earlier mjxreward train")


def eval(  # noqa: A001 - the subcommand's name
    run_dir: tyro.conf.Positional[pathlib.Path],
    episodes: int = 100,
    seed_index: int = 0,
    seed: int = 12345,
    layouts: Literal["run", "heldout", "fresh"] = "run",
    heldout_n: Optional[int] = None,
    figure: Optional[pathlib.Path] = None,
    diagnose: bool = False,
) -> None:
    """Evaluate a trained run's policy deterministically and print the metrics as JSON.

    Args:
      run_dir: the training run directory.
      episodes: number of evaluation episodes (fresh random starts; layouts=run). On a
        fixed layout with no start noise all are the same episode, and one is played.
      seed_index: which of the run's seeds to evaluate.
      seed: RNG seed of the evaluation episodes.
      layouts: run (the run's own layouts), heldout (one episode on each of the
        scene's seeded held-out layouts, or the workspace set for a run trained with
        randomize=workspace: the set the tuning stages were chosen on) or fresh (the same
        on the fresh held-out set, drawn alike under its own seed and never used for a
        choice; refused for a cell of a tuning experiment; docs/environments.md).
      heldout_n: how many held-out layouts (layouts=heldout or fresh; default 1000, or for
        a workspace-level run 3000: 1000 per obstacle count).
      figure: layouts=heldout or fresh: write a top view of the failures here (default
        RUN_DIR/heldout.png, or RUN_DIR/heldout_fresh.png); with --diagnose, the diagnosis
        figure (default RUN_DIR/diagnosis.png).
      diagnose: instead, classify every seed (converged, parked near the target,
        collided, stalled far away; docs/results.md) from its evaluations, play one
        episode of each seed's last policy and draw its distance to the target and where
        the hand ends; for a DDPG run, also its critic against Monte Carlo returns,
        exploration, saturation and replay per checkpoint (evidence/ddpg_diagnosis.py).
    """
    if diagnose:
        from mjxreward.evidence import anatomy, ddpg_diagnosis

        _need_run_dir(run_dir)
        outcomes, path = anatomy.diagnose_run(run_dir, figure)
        print(anatomy.format_outcomes(outcomes) + ("" if path is None else f"\nfigure: {path}"))
        print(ddpg_diagnosis.diagnose_text(run_dir))
        return
    if layouts in ("heldout", "fresh"):
        _need_run_dir(run_dir, "")
        default = run_dir / ("heldout.png" if layouts == "heldout" else "heldout_fresh.png")
        return _eval_heldout(run_dir, heldout_n, seed_index, seed, figure or default, layouts)
    from mjxreward import runner

    _need_run_dir(run_dir)
    metrics = runner.evaluate(run_dir, episodes=episodes, seed=seed, seed_index=seed_index)
    print(json.dumps({k: float(v) for k, v in metrics.items() if k != "per_episode"}, indent=2))


def _eval_heldout(run_dir: pathlib.Path, n: Optional[int], seed_index: int, seed: int,
                  figure: pathlib.Path, layouts: str = "heldout") -> None:
    from mjxreward.experiments.heldout_scores import score_seed

    if n is not None and n < 1:
        raise UsageError(f"--heldout-n must be >= 1, got {n}")
    print(json.dumps(score_seed(run_dir, seed_index, n, figure, seed, layouts), indent=2))


def experiment(
    name: tyro.conf.Positional[str],
    scale: Literal["smoke", "default", "paper"] = "smoke",
    out: Optional[pathlib.Path] = None,
    workers: int = 1,
    publish: Optional[pathlib.Path] = None,
    only: tuple[str, ...] = (),
    status: bool = False,
    rebuild: bool = False,
    import_from: Optional[pathlib.Path] = None,
    share_from: tuple[pathlib.Path, ...] = (),
    executor: Literal["local", "ray", "slurm"] = "local",
    address: Optional[str] = None,
    max_retries: int = 2,
    gpus_per_cell: float = 0,
    partition: Optional[str] = None,
    time_min: int = 24 * 60,
    slurm_cluster: Literal["slurm", "local"] = "slurm",
) -> None:
    """Run one of the paper's experiments (train/experiments/NAME.toml) and write report.md.

    Args:
      name: table2, table3, table4 or table5 (or a path to a spec .toml).
      scale: smoke (CI, minutes), default (a 2-core CPU, see each spec), paper (30 seeds).
      out: output directory (default runs/NAME-SCALE); rerunning resumes unfinished cells.
        Ctrl-C or SIGTERM checkpoints the running cells and exits (status 128 + signal).
      workers: cells trained at a time, one process each (2 on a 2-core CPU: ~1.7x faster).
      publish: also copy report.md, curves.csv, provenance.json and the figures here
        (e.g. results/table5). Refused, before anything trains, from a git tree that is not
        clean (a tracked or unignored file changed), or for an --out that ran from one.
      only: run a slice of the grid, KEY=VALUE, repeatable (--only scene=A --only
        reward=sa --only reward=sparse); the report covers that slice.
      status: train nothing; print where the experiment in --out stands (each cell done,
        part-way or not started, and the time left at --workers, estimated from the
        rates its cells measured). Safe beside a running experiment.
      rebuild: train nothing; rebuild report.md and the figures of --out (a run, or a
        published folder such as results/table5) from its curves.csv with this version's
        statistics, and record the rebuild in its provenance.json.
      import_from: a published folder (results/NAME): its cells that the spec at --scale
        still trains the same way are written into --out as finished cells, so only the
        cells the spec changed train (a cell given more seeds trains only the new ones).
      share_from: another experiment's folder (runs/table5-default), repeatable: its finished
        cells trained as this spec asks (all but the seed count) are copied in, checkpoints
        and all, so a cell two tables name trains once. Taken before --import-from.
      executor: local (this machine, --workers processes), ray (one task per cell) or
        slurm (one job per cell, through submitit); docs/cluster.md.
      address: ray: the cluster to join (auto, ray://HEAD:10001; default: start one here).
      max_retries: ray, slurm: restarts of a cell whose task was lost (it resumes).
      gpus_per_cell: ray, slurm: GPUs per cell's task (0: one CPU).
      partition: slurm: the partition (default: the cluster's).
      time_min: slurm: each job's time limit in minutes (a job cut off resumes).
      slurm_cluster: slurm: `local` runs the jobs here (a dry run of the SLURM path).
    """
    from mjxreward import experiments
    from mjxreward.cluster import executor_from_options

    spec = experiments.load_spec(name)
    if only:
        keep: dict[str, list] = {}
        for key, value in parse_pairs(only, "--only", "scene=A"):
            keep.setdefault(key, []).append(value)
        spec = spec.restrict(**keep)
    out = out or pathlib.Path(f"runs/{spec.name}-{scale}")
    if rebuild:
        if not (out / "curves.csv").is_file():
            raise UsageError(f"--out {str(out)!r} holds no curves.csv to rebuild a report from; "
                             "give a published folder (results/NAME) or an experiment's --out")
        print(f"report: {experiments.rebuild(spec, out, scale)}")
        return
    if status:
        if not experiments.cells_dir(out).is_dir():
            raise UsageError(f"--out {str(out)!r} holds no experiment (no cells/ folder); "
                             "give the --out of an earlier mjxreward experiment")
        print(experiments.format_progress(experiments.experiment_progress(spec, scale, out), workers))
        n_heldout = spec.heldout_layouts(scale)
        if n_heldout is not None:  # scored after training, not in the estimate
            from mjxreward.experiments.heldout_scores import heldout_progress

            names = [experiments.cell_name(c) for c in spec.cells()]
            for layouts in spec.heldout_sets(scale):
                print(heldout_progress(out, names, n_heldout, layouts))
        return
    if publish is not None:
        experiments.run.check_publish_tree(out, publish)
    for src in share_from:
        if not experiments.cells_dir(src).is_dir():
            raise UsageError(f"--share-from {str(src)!r} is not an experiment folder (no "
                             "cells/ in it), e.g. runs/table5-default")
    if import_from is not None:
        if not (import_from / "curves.csv").is_file() or not (import_from / "provenance.json").is_file():
            raise UsageError(f"--import-from {str(import_from)!r} is not a published folder "
                             "(it needs curves.csv and provenance.json), e.g. results/table5")
    exp = experiments.Experiment.of(spec, scale, out)
    if share_from:
        experiments.share_cells(exp, share_from)
    if import_from is not None:
        experiments.import_published(exp, import_from)
    # a ValueError names the bad option's value: one line, exit status 2, like a UsageError
    where = executor_from_options(executor, workers=workers, address=address, max_retries=max_retries,
                                  gpus=gpus_per_cell, partition=partition, time_min=time_min,
                                  cluster=slurm_cluster)
    try:
        report = experiments.run_experiment(spec, scale, out, executor=where)
    except experiments.CellInterrupted as e:  # a requested stop, not a failure: no traceback
        print(f"mjxreward: stopped: {e}", file=sys.stderr)
        raise SystemExit(128 + e.signum) from None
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
    from mjxreward.video import rendering as render_lib

    out = out or run_dir / "rollout.mp4"
    render_lib.check_video_args(out, episodes, width, height)
    _need_run_dir(run_dir)

    path = render_lib.render_run(run_dir, out, episodes=episodes, seed_index=seed_index,
                                 width=width, height=height)
    print(f"video: {path}")


BENCH_SUITES = (*bench_registry.SUITES, *bench_registry.LONG, "all")  # the registry's, not a copy


def bench(suite: tyro.conf.Positional[Literal[BENCH_SUITES]] = "all") -> None:
    """Print benchmark figures (see mjxreward/bench/).

    Options of a suite follow its name and go to it unparsed, e.g.
    mjxreward bench planner --run RUN --layouts 100 (python -m mjxreward.bench SUITE --help
    lists them).

    Args:
      suite: which benchmark.
    """
    bench_registry.main([suite])


def analyze(tool: tyro.conf.Positional[Literal[ANALYSES]]) -> None:
    """Print the failure evidence (mjxreward/evidence/analyses.py). A tool's arguments
    follow its name, e.g. mjxreward analyze anatomy results/table4.

    Args:
      tool: which analysis.
    """
    from mjxreward.evidence import analyses

    analyses.main([tool])


COMMANDS = {"train": train, "eval": eval, "experiment": experiment, "render": render,
            "bench": bench, "analyze": analyze}


#: Errors that come from what the user typed or pointed at: one line, exit status 2.
#: (The package raises ValueError, with a message naming the bad value, for bad input;
#: checkpoint refusals are ValueErrors too.)
USER_ERRORS = (ValueError, ConfigError, FileNotFoundError, NotADirectoryError)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``mjxreward`` console script.

    Errors caused by the input print ``mjxreward: error: <message>`` on one line and exit
    with status 2; ``--debug`` (or ``MJXREWARD_DEBUG=1``) shows their traceback instead.
    Internal errors keep their traceback.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args or os.environ.get("MJXREWARD_DEBUG", "") not in ("", "0")
    args = [a for a in args if a != "--debug"]
    args = ["".join((ALIASES.get(head, head), sep, value))
            for head, sep, value in (a.partition("=") for a in args)]
    try:
        if len(args) >= 2 and args[0] == "bench" and args[1] not in ("-h", "--help"):
            # A suite parses its own options (argparse), which tyro would refuse.
            return bench_registry.main(args[1:])
        if len(args) >= 2 and args[0] == "analyze" and args[1] not in ("-h", "--help"):
            from mjxreward.evidence import analyses  # a tool parses its own arguments

            return analyses.main(args[1:])
        if args and args[0] == "train":
            from mjxreward.runner.presets import expand_preset

            args = expand_preset(args)
        if args and args[0] in MULTI_FLAGS:
            args = merge_repeated(args, MULTI_FLAGS[args[0]])
        check_choices(args)
        commands = dict(COMMANDS)
        if args and args[0] == "train":
            algorithm = chosen_algorithm(args)
            check_agent_options(args, algorithm)
            commands["train"] = train_command(train, algorithm)
        tyro.extras.subcommand_cli_from_dict(
            commands, args=args,
            description=__doc__.split("\n\n")[0] + " (--debug: tracebacks for input errors)",
        )
    except USER_ERRORS as e:
        if debug:
            raise
        message = " ".join(str(e).split())  # one line, whatever the message's layout
        print(f"mjxreward: error: {message}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
