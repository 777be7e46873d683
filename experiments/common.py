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
