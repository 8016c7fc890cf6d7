"""One tiny scene-A configuration shared by the end-to-end tests that need the real MJX
scene but no learning: as CLI options (``TINY``) and as a one-cell experiment
(``TINY_SPEC``, whose cell's TrainConfig is the same run's). Tests in one worker that train
it reuse its traced programs; other processes can find its compiled programs in the
persistent compilation cache."""

# 10 iterations, a checkpoint every 2, so a run killed after checkpoint 4 is interrupted
# half-way.
TINY = ["--scene", "A", "--reward", "sa", "--seeds", "2", "--num-envs", "8",
        "--num-minibatches", "2", "--unroll-length", "5", "--timesteps", "400",
        "--policy-hidden", "16", "--value-hidden", "16", "--eval-interval", "2",
        "--eval-episodes", "2", "--episode-length", "20", "--checkpoint-interval", "2",
        "--reward-param", "sequence_length=5", "--quiet"]


# TINY as a one-cell experiment: the same TrainConfig, so a cell trained after the CLI's tiny
# run compiles nothing new (in its process) or loads it from the persistent cache (in another).
TINY_SPEC = """
name = "tiny_stop"
title = "Stop and resume on scene A"
[grid]
scene = ["A"]
reward = ["sa"]
algorithm = ["ppo"]
sequence_length = [5]
[scales.smoke]
seeds = 2
num_envs = 8
num_minibatches = 2
unroll_length = 5
timesteps = 400
policy_hidden = [16]
value_hidden = [16]
eval_interval = 2
eval_episodes = 2
episode_length = 20
checkpoint_interval = 2
"""
