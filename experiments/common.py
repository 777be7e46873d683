"""Small helpers shared by the command-line tools (no algorithms here)."""

from __future__ import annotations

import json
import os
import platform
import tempfile
from typing import Any


def device_info() -> dict[str, Any]:
  """Names the accelerator (or CPU) that produced a figure."""
  import jax

  devices = jax.devices()
  d = devices[0]
  kind = getattr(d, "device_kind", d.platform)
  if d.platform == "cpu":
    kind = f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores)"
  return {
      "platform": d.platform,
      "device_kind": kind,
      "device_count": len(devices),
      "jax_version": jax.__version__,
      "name": f"{len(devices)} x {kind}" if len(devices) > 1 else kind,
  }


CACHE_ENV = "MJX_GRASP_COMPILATION_CACHE"
_CACHE_OFF = ("off", "0", "false", "no", "none")


def enable_compilation_cache(log=print) -> str | None:
  """Turns on JAX's persistent compilation cache for a command-line run; call it before anything compiles.

  A rerun, a resumed run, or an evaluation or sweep of the same shapes then loads its compiled programs from disk
  instead of compiling them again: the ``smoke`` training run took 278 s the first time and 44 s the second on the
  2-core CPU (peak memory 7.4 GB against 1.8 GB), its two cached programs 4.7 MB on disk. Only programs that took
  at least ``jax_persistent_cache_min_compile_time_secs`` (1 s) to compile are stored.

  The folder is, first found: JAX's own setting (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``), then
  ``$MJX_GRASP_COMPILATION_CACHE``, then ``$XDG_CACHE_HOME/mjx_grasp/jax`` (``~/.cache/mjx_grasp/jax``).
  ``MJX_GRASP_COMPILATION_CACHE=off`` leaves the cache off. Benchmarks do not call this: they time compiles.

  Returns:
    the cache folder, or None when the cache is off.
  """
  import jax

  setting = os.environ.get(CACHE_ENV, "").strip()
  if setting.lower() in _CACHE_OFF:
    return None
  if jax.config.jax_compilation_cache_dir:
    return jax.config.jax_compilation_cache_dir
  path = setting or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mjx_grasp",
                                 "jax")
  try:
    os.makedirs(path, exist_ok=True)
  except OSError as e:
    log(f"compilation cache off: cannot create {path} ({e}); set {CACHE_ENV} to a writable folder, or to off")
    return None
  jax.config.update("jax_compilation_cache_dir", path)
  return path


def write_json_atomic(path: str, payload: Any) -> None:
  """Writes JSON via a temporary file + rename, so readers never see half a file."""
  directory = os.path.dirname(os.path.abspath(path))
  os.makedirs(directory, exist_ok=True)
  fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".json")
  try:
    with os.fdopen(fd, "w") as f:
      json.dump(payload, f, indent=2, sort_keys=False, default=_jsonable)
      f.write("\n")
    os.replace(tmp, path)
  except BaseException:
    if os.path.exists(tmp):
      os.unlink(tmp)
    raise


def _jsonable(x: Any) -> Any:
  import numpy as np

  if isinstance(x, np.generic):
    return x.item()
  if isinstance(x, np.ndarray):
    return x.tolist()
  if hasattr(x, "__array__"):
    return np.asarray(x).tolist()
  raise TypeError(f"not JSON serialisable: {type(x).__name__}")
