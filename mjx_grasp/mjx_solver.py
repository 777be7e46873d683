"""The Newton solver's Hessian for elliptic friction cones, without MJX's dense nefc x nefc matrix.

MJX's JAX solver (``mujoco.mjx._src.solver._update_gradient``) builds the Newton Hessian of an elliptic-cone model
as ``J^T C J``, with ``C`` a dense nefc x nefc matrix: the constraint impedances ``D * active`` on its diagonal plus
every contact's cone Hessian block ``H_c``, added one contact at a time. It does this in every solver iteration. The
push-grasp scene has nefc = 536 rows and 176 contacts: 176 updates of a 536 x 536 matrix, then a 50 x 536 x 536
product, per scene and iteration. On a GPU, vmapped over a batch, that matrix is B x 1.1 MB. (That is the scene
with ``SceneConfig(cone="elliptic")``, every config's default until 2026-12-24; pyramidal cones, the default since,
have no cone Hessian blocks, and `update_gradient` hands them to MJX's own code.)

The same Hessian, without ``C``, is

    J^T diag(D * active) J  +  sum_c  J_c^T H_c J_c

with ``J_c`` the contact's own condim rows of ``J`` (a gather with static indices). It is the same sum in exact
arithmetic; in float32 the two differ by rounding (`tests/test_mjx_solver.py` compares the solver's results).

`install()` swaps MJX's function for `update_gradient` below (the rest of it is MJX's code, unchanged) when the
installed MJX has the dense form; a later MJX without it is left alone. ``import mjx_grasp`` installs it;
``MJX_GRASP_DENSE_CONE_HESSIAN=1`` in the environment keeps MJX's own (for comparisons:
``python -m experiments.bench --suite physics --variants "cone=elliptic;cone=elliptic,cone_hessian=dense"``).
"""

from __future__ import annotations

import inspect
import os

import jax
import jax.numpy as jnp
import numpy as np

_DENSE_MARK = "jp.diag(d._impl.efc_D * ctx.active)"  # MJX's dense C, the line this module replaces
_original = None


def _cone_blocks(d) -> list[tuple[int, np.ndarray, np.ndarray]]:
  """Per condim of the elliptic (dim > 1) contacts: (condim, their index among those contacts, their J rows)."""
  contact = d._impl.contact
  dim = np.asarray(contact.dim)  # static: the contact layout is fixed at put_model
  address = np.asarray(contact.efc_address)[dim > 1]
  dim = dim[dim > 1]
  blocks = []
  for condim in np.unique(dim):
    which = np.nonzero(dim == condim)[0]
    blocks.append((int(condim), which, address[which][:, None] + np.arange(condim)))
  return blocks


def elliptic_newton_hessian(d, ctx) -> jax.Array:
  """``J^T diag(D * active) J + sum_c J_c^T H_c J_c`` (nv x nv), MJX's ``J^T C J`` without ``C``."""
  efc_j = d._impl.efc_J
  h = (efc_j.T * (d._impl.efc_D * ctx.active)) @ efc_j
  for condim, which, rows in _cone_blocks(d):
    j_c = efc_j[rows]  # (k, condim, nv)
    h_c = ctx.h[which, :condim, :condim]  # (k, condim, condim)
    h = h + jnp.einsum("kin,kij,kjm->nm", j_c, h_c, j_c)
  return h


def update_gradient(m, d, ctx):
  """MJX's ``_update_gradient`` with the elliptic Newton Hessian from `elliptic_newton_hessian`."""
  from mujoco.mjx._src import support
  from mujoco.mjx._src.types import ConeType, SolverType

  if m.opt.solver != SolverType.NEWTON or m.opt.cone != ConeType.ELLIPTIC:
    return _original(m, d, ctx)
  grad = ctx.Ma - d.qfrc_smooth - ctx.qfrc_constraint
  h = support.full_m(m, d) + elliptic_newton_hessian(d, ctx)
  h_sym = (h + h.T) * 0.5  # as MJX: symmetrised for the Cholesky
  mgrad = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(h_sym), grad)
  return ctx.replace(grad=grad, Mgrad=mgrad)


def installed() -> bool:
  """Whether MJX's solver uses `update_gradient` now."""
  from mujoco.mjx._src import solver
  return solver._update_gradient is update_gradient


def install(enabled: bool = True) -> bool:
  """Puts `update_gradient` into MJX's solver (``enabled``) or MJX's own back; returns whether it is in now.

  It takes effect for programs traced afterwards (a compiled program keeps the Hessian it was traced with). Does
  nothing where the installed MJX has no dense cone Hessian to replace."""
  global _original
  from mujoco.mjx._src import solver
  if _original is None:
    current = solver._update_gradient
    try:
      dense = _DENSE_MARK in inspect.getsource(current)
    except (OSError, TypeError):
      dense = False
    if not dense:
      return False
    _original = current
  solver._update_gradient = update_gradient if enabled else _original
  return enabled


def install_default() -> None:
  """`install`, unless ``MJX_GRASP_DENSE_CONE_HESSIAN=1`` asks for MJX's own."""
  if os.environ.get("MJX_GRASP_DENSE_CONE_HESSIAN", "") not in ("1", "true", "True"):
    install(True)
