"""XLA flags that make MJX fast and safe on CPU, applied before JAX starts.

Measured on the 2-core CI class of machine (jax 0.9.2, mujoco-mjx 3.17): an MJX step of
the 6-DOF arm ran several times faster with the CPU fusion emitters off, and the
concurrency-optimised CPU scheduler was behind intermittent deadlocks at large batches.
Both flags only affect the CPU backend. A flag the user already names in ``XLA_FLAGS`` is
left as the user set it; ``MJXREWARD_NO_XLA_FLAGS=1`` disables this module entirely.
"""

from __future__ import annotations

import os

CPU_FLAGS = {
    "--xla_cpu_use_fusion_emitters": "false",
    "--xla_cpu_enable_concurrency_optimized_scheduler": "false",
}


def with_host_devices(n: int, environ: dict | None = None) -> dict:
    """A copy of ``environ`` (default ``os.environ``) whose ``XLA_FLAGS`` make a child
    process see ``n`` XLA CPU devices (one per core); unchanged for ``n <= 1``."""
    env = dict(os.environ if environ is None else environ)
    if n > 1:
        flag = f"--xla_force_host_platform_device_count={n}"
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + flag).strip()
    return env


def configure_xla_flags(environ: dict | None = None) -> str:
    """Appends the CPU flags to ``XLA_FLAGS`` unless the user set them.

    Must run before the first JAX computation (``mjxreward.envs`` does it at import).

    Args:
      environ: the environment mapping to edit (default ``os.environ``).

    Returns:
      The resulting value of ``XLA_FLAGS``.
    """
    env = os.environ if environ is None else environ
    current = env.get("XLA_FLAGS", "")
    if env.get("MJXREWARD_NO_XLA_FLAGS") == "1":
        return current
    parts = current.split()
    for flag, value in CPU_FLAGS.items():
        if not any(p.split("=")[0] == flag for p in parts):
            parts.append(f"{flag}={value}")
    env["XLA_FLAGS"] = " ".join(parts)
    return env["XLA_FLAGS"]
