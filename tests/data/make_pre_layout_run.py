"""Writes tests/data/pre_layout_run: a toy-scene run directory whose checkpoint was written
by mjxreward before the package layout moved to subpackages (commit addf44d, through the
then-current ``mjxreward.training``). tests/test_layout.py resumes it with the current code.

Run from the repository root of a checkout of that commit (its ``mjxreward.training`` and
``mjxreward.train_toy`` were removed in 0.3): ``python tests/data/make_pre_layout_run.py``.

Its floats are those of the CPU that ran it (XLA's default level): XLA's CPU code rounds
differently in the last bits on other processor models, so the test compares them with a
fresh run within a stated tolerance, never bit for bit.
"""

import shutil
from pathlib import Path

OUT = Path(__file__).resolve().parent / "pre_layout_run"
CONFIG = dict(scene="toy", reward="position", seeds=2, num_envs=16, unroll_length=4,
              num_minibatches=2, num_epochs=1, policy_hidden=(8,), value_hidden=(8,),
              episode_length=20, eval_interval=1, eval_episodes=4, checkpoint_interval=2,
              checkpoint_keep=1, timesteps=16 * 4 * 2)

if __name__ == "__main__":
    from mjxreward import training  # the 0.1 layout's modules (see above)
    from mjxreward.train_toy import make_toy

    training.register_scene("toy", make_toy)
    shutil.rmtree(OUT, ignore_errors=True)
    training.train(training.TrainConfig(**CONFIG), run_dir=OUT, verbose=False)
    shutil.rmtree(OUT / "tb")  # TensorBoard events: not needed to resume
    (OUT / "learning_curve.png").unlink()
