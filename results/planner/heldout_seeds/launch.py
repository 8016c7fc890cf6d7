"""Runs ``python -m mjxreward.bench ...`` from the worktree in sys.argv[1], not from the
editable install's /work/main (its meta-path finder would win over sys.path)."""
import runpy, sys
root = sys.argv.pop(1)
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in type(f).__module__.lower()]
sys.path.insert(0, root)
import mjxreward  # noqa
assert mjxreward.__file__.startswith(root), mjxreward.__file__
sys.argv[0] = "mjxreward.bench"
runpy.run_module("mjxreward.bench", run_name="__main__", alter_sys=True)
