"""The elliptic-cone Newton Hessian without MJX's dense nefc x nefc matrix (mjx_grasp/mjx_solver.py)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import solver

import mjx_grasp  # noqa: F401  (installs the blocked Hessian)
from mjx_grasp import mjx_solver

pytestmark = pytest.mark.skipif(mjx_solver._original is None,
                                reason="this MJX has no dense cone Hessian to replace")


@pytest.fixture(scope="module")
def sliding_scene(sliding_pair):
  """Two objects settled on the table, then one of them sliding: contacts in every zone of the cone."""
  model, _, m, d = sliding_pair
  # The Hessian is for elliptic cones: with pyramidal ones both paths would run MJX's own code and agree trivially.
  assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
  return m, jax.jit(lambda d: mjx.forward(m, d))(d)


def test_importing_the_library_installs_it():
  assert mjx_solver.installed()


def test_blocked_hessian_is_mjx_dense_one(sliding_scene):
  """J^T diag(D a) J + sum_c J_c^T H_c J_c against J^T C J with C built densely, as MJX does, for random cone
  blocks and active rows (so no contact zone is left untested)."""
  m, d = sliding_scene
  ctx = solver.Context.create(m, d, grad=False)
  dim = np.asarray(d._impl.contact.dim)
  address = np.asarray(d._impl.contact.efc_address)[dim > 1]
  dims = dim[dim > 1]
  assert len(dims) > 0
  k_h, k_a = jax.random.split(jax.random.PRNGKey(0))
  blocks = jax.random.normal(k_h, (len(dims), 6, 6))
  blocks = blocks + jnp.swapaxes(blocks, 1, 2)
  active = jax.random.bernoulli(k_a, 0.5, d._impl.efc_D.shape).astype(jnp.float32)
  ctx = ctx.replace(h=blocks, active=active)

  efc_j, efc_d = np.asarray(d._impl.efc_J, np.float64), np.asarray(d._impl.efc_D, np.float64)
  c = np.diag(efc_d * np.asarray(active))
  for i, (condim, addr) in enumerate(zip(dims, address)):
    c[addr:addr + condim, addr:addr + condim] += np.asarray(blocks[i, :condim, :condim], np.float64)
  expected = efc_j.T @ c @ efc_j

  got = np.asarray(jax.jit(mjx_solver.elliptic_newton_hessian)(d, ctx))
  scale = np.abs(expected).max()
  assert scale > 0
  np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5 * scale)


def test_solve_with_it_matches_mjx_own(sliding_scene):
  m, d = sliding_scene
  solve = lambda d: solver.solve(m, d)  # noqa: E731
  try:
    mjx_solver.install(False)
    assert not mjx_solver.installed()
    dense = jax.jit(solve)(d)
  finally:
    mjx_solver.install(True)
  blocked = jax.jit(solve)(d)
  assert mjx_solver.installed()
  for name in ("qacc", "qfrc_constraint"):
    a, b = np.asarray(getattr(dense, name)), np.asarray(getattr(blocked, name))
    assert np.all(np.isfinite(b))
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-4 * max(np.abs(a).max(), 1.0), err_msg=name)
  force = np.asarray(blocked._impl.efc_force)
  assert np.abs(force).max() > 0  # the contacts carry load: the comparison is not of zeros
