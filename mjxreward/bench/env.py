"""Env benchmark: ``python -m mjxreward.bench env [--quick] [--batches 1 64] ...``.

For each scene, batch and reward it prints the throughput of the full env step
(``jit(vmap(env.step))`` in a ``lax.scan`` of ``--steps`` control steps: physics substeps,
observation and reward), the bare MJX substeps that step runs (the same k ``mjx.step``
calls in the same scans, nothing else), their ratio, the compile time, and native MuJoCo
on the same scene (``mujoco.mj_step`` on one thread and ``mujoco.rollout`` on
``--threads`` threads), all in env steps/s (one env step = k physics steps), so the
env/bare and env/native ratios print side by side.

Each (scene, batch) group runs in a worker subprocess that prints one result per line;
a measurement that prints nothing for ``--timeout`` seconds is reported as TIMEOUT and its
worker is killed (MJX on CPU has deadlocked intermittently at batch >= 3072), then the
group's remaining measurements go on in a fresh worker.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from mjxreward._xla import with_host_devices

DEFAULT_BATCHES = (1, 64, 1024, 4096)


def _parser():
    from mjxreward.rewards import REWARDS

    p = argparse.ArgumentParser(prog="python -m mjxreward.bench env", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenes", nargs="+", default=["A", "B"])
    p.add_argument("--rewards", nargs="+", default=sorted(REWARDS))
    p.add_argument("--batches", nargs="+", type=int, default=list(DEFAULT_BATCHES))
    p.add_argument("--steps", type=int, default=10, help="control steps per timed scan")
    p.add_argument("--reps", type=int, default=3, help="timed calls per measurement (best kept)")
    p.add_argument("--threads", type=int, default=2, help="threads for mujoco.rollout")
    p.add_argument("--timeout", type=float, default=300.0, help="seconds per measurement")
    p.add_argument("--host-devices", type=int, default=None,
                   help="split the batch over N XLA CPU devices in the worker (default: --threads, "
                        "so MJX and mujoco.rollout use the same cores; 1 = one XLA device)")
    p.add_argument("--quick", action="store_true", help="scene A, rewards sa and sparse, batches 1 and 64")
    p.add_argument("--worker", nargs=2, metavar=("SCENE", "BATCH"), help=argparse.SUPPRESS)
    p.add_argument("--skip", type=int, default=0, help=argparse.SUPPRESS)
    return p


# ------------------------------------------------------------------ the worker


def _timed(fn, args, reps):
    import jax

    t = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return compile_s, best


def _worker(scene: str, batch: int, rewards, steps: int, reps: int, skip: int):
    import mjxreward  # noqa: F401  (XLA flags before JAX starts)
    import jax
    from mujoco import mjx

    from mjxreward.envs.arm import make

    jobs = ["bare"] + list(rewards)
    for job in jobs[skip:]:
        env = make(scene, "sa" if job == "bare" else job)
        keys = jax.random.split(jax.random.PRNGKey(0), batch)
        state = jax.jit(jax.vmap(env.reset))(keys)
        action = jax.random.uniform(jax.random.PRNGKey(1), (batch, env.action_size), minval=-0.3, maxval=0.3)
        if job == "bare":
            mx, k = env.mjx_model, env.n_substeps
            ctrl = action * env._ctrl_limit

            def substeps(d):
                return jax.lax.scan(lambda x, _: (mjx.step(mx, x), None), d, None, length=k)[0]

            def run(d):
                return jax.lax.scan(lambda x, _: (jax.vmap(substeps)(x), None), d, None, length=steps)[0]

            args = (state.pipeline_state.replace(ctrl=ctrl),)
        else:
            vstep = jax.vmap(env.step)

            def run(s):
                return jax.lax.scan(lambda x, _: (vstep(x, action), None), s, None, length=steps)[0]

            args = (state,)
        if jax.device_count() > 1 and batch % jax.device_count() == 0:
            # One XLA CPU device per core: the batch axis is split across them (SPMD); a
            # batch that does not divide runs on one device.
            from jax.sharding import Mesh, NamedSharding, PartitionSpec

            mesh = Mesh(jax.devices(), ("batch",))
            args = jax.device_put(args, NamedSharding(mesh, PartitionSpec("batch")))
        compile_s, best = _timed(jax.jit(run), args, reps)
        print(json.dumps({"job": job, "compile_s": compile_s, "steps_per_s": batch * steps / best,
                          "substeps": env.n_substeps}), flush=True)


# ------------------------------------------------------------------ native MuJoCo


def _native(scene: str, threads: int, seconds: float = 1.0):
    import mujoco
    import numpy as np
    from mujoco import rollout

    from mjxreward.envs.arm import make

    env = make(scene, "sa")
    m, k = env.mj_model, env.n_substeps
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    limit = env._ctrl_limit

    def reset(dd):
        mujoco.mj_resetDataKeyframe(m, dd, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home"))

    reset(d)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        d.ctrl[:] = rng.uniform(-0.3, 0.3, 6) * limit
        for _ in range(k):
            mujoco.mj_step(m, d)
        n += 1
        if n % 150 == 0:
            reset(d)
    single = n / (time.perf_counter() - t0)

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    reset(d)
    s0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    batch, horizon = 64, 150 * k
    state = np.tile(s0, (batch, 1))
    ctrl = np.repeat(rng.uniform(-0.3, 0.3, (batch, 150, 6)) * limit, k, axis=1)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    with rollout.Rollout(nthread=threads) as r:
        r.rollout(m, datas, state, ctrl)
        best = float("inf")
        for _ in range(3):
            t = time.perf_counter()
            r.rollout(m, datas, state, ctrl)
            best = min(best, time.perf_counter() - t)
    return single, batch * horizon / k / best


# ------------------------------------------------------------------ the driver


def _run_group(scene, batch, rewards, args):
    """Yields (job, result-or-None) for bare + each reward, with a watchdog per job."""
    jobs = ["bare"] + list(rewards)
    done = 0
    while done < len(jobs):
        cmd = [sys.executable, "-m", "mjxreward.bench.env", "--worker", scene, str(batch),
               "--rewards", *rewards, "--steps", str(args.steps), "--reps", str(args.reps),
               "--skip", str(done)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                env=with_host_devices(args.host_devices))
        os.set_blocking(proc.stdout.fileno(), False)
        buf, last = "", time.monotonic()
        while True:
            try:
                chunk = proc.stdout.read()
            except (BlockingIOError, TypeError):
                chunk = None
            if chunk:
                buf += chunk
                last = time.monotonic()
                while "\n" in buf:
                    line, buf = buf.split("\n", 1)
                    if line.startswith("{"):
                        yield jobs[done], json.loads(line)
                        done += 1
            if proc.poll() is not None and not chunk:
                if done < len(jobs):  # crashed: report this job and go on
                    yield jobs[done], {"error": f"worker exited with {proc.returncode}"}
                    done += 1
                break
            if time.monotonic() - last > args.timeout:
                proc.kill()
                proc.wait()
                yield jobs[done], {"error": f"TIMEOUT after {args.timeout:.0f} s"}
                done += 1
                break
            time.sleep(0.05)


def main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.worker:
        _worker(args.worker[0], int(args.worker[1]), args.rewards, args.steps, args.reps, args.skip)
        return
    if args.host_devices is None:
        args.host_devices = args.threads
    if args.quick:
        args.scenes, args.rewards, args.batches = ["A"], ["sa", "sparse"], [1, 64]
    import jax

    import mjxreward  # noqa: F401

    print(f"jax {jax.__version__}, devices {jax.devices()}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    print(f"cpu cores: {os.cpu_count()}; scan of {args.steps} control steps; best of {args.reps}; "
          f"MJX batch split over {args.host_devices} XLA CPU device(s) where it divides")
    for scene in args.scenes:
        single, multi = _native(scene, args.threads)
        print(f"\nscene {scene}: native MuJoCo mj_step (1 thread) {single:,.0f} env steps/s, "
              f"mujoco.rollout ({args.threads} threads) {multi:,.0f} env steps/s")
        print(f"{'reward':>9} {'batch':>6} {'env st/s':>10} {'bare st/s':>10} {'env/bare':>8} "
              f"{'env/native':>10} {'compile s':>9}")
        for batch in args.batches:
            bare = None
            for job, res in _run_group(scene, batch, args.rewards, args):
                if "error" in res:
                    print(f"{job:>9} {batch:>6} {res['error']}", flush=True)
                    continue
                sps = res["steps_per_s"]
                if job == "bare":
                    bare = sps
                    print(f"{'(bare)':>9} {batch:>6} {'':>10} {sps:>10,.0f} {'':>8} "
                          f"{sps / multi:>10.2f} {res['compile_s']:>9.1f}", flush=True)
                    continue
                ratio = f"{sps / bare:.2f}" if bare else "-"
                print(f"{job:>9} {batch:>6} {sps:>10,.0f} {bare or 0:>10,.0f} {ratio:>8} "
                      f"{sps / multi:>10.2f} {res['compile_s']:>9.1f}", flush=True)
    print("\nenv/native: env steps/s over mujoco.rollout's; a step is "
          f"{make_substeps()} physics substeps (control_dt / physics_dt).")


def make_substeps() -> int:
    from mjxreward.envs.arm import ENV_DEFAULTS

    return int(round(ENV_DEFAULTS["control_dt"] / ENV_DEFAULTS["physics_dt"]))


if __name__ == "__main__":
    main()
