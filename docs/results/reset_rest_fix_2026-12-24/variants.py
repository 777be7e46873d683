"""Prototype variants of the world, built by patching (the library is not edited).

roll:   condim 6 (torsional + rolling friction) on the round shapes' geoms only (`ROUND`), others stay condim 3.
settle: after the fixed settling, step in blocks while any in-workspace active object moves, capped
        (`settle_until_rest`, a lax.while_loop).
"""
from __future__ import annotations

import contextlib
import re

import jax
import jax.numpy as jnp
import numpy as np

import mjx_grasp  # noqa: F401  (installs the blocked cone Hessian, as the library does)
from mjx_grasp.push_grasp import env as env_lib
from mjx_grasp.push_grasp import scene as scene_lib

ROUND = ("cylinder", "disc", "half_cylinder")  # the shapes of objects.SHAPES with a polygonised round side


@contextlib.contextmanager
def round_condim6(rolling: float = 0.002, torsional: float = 0.005, shapes=ROUND):
  """While active, scene.build_model gives the geoms of ``shapes`` condim 6 and friction "mu torsional rolling".

  MuJoCo mixes a contact's condim as the max of its two geoms' and each friction coefficient as the max, so every
  contact of a round object (table, other objects, pads) gets condim 6 with these torsional / rolling values.
  """
  orig = scene_lib._model_xml
  pat = re.compile(r'(<geom name="slot\d+_part\d+" type="mesh" mesh="(?:' + "|".join(shapes)
                   + r')_part\d+"[^>]*?)condim="3" friction="([0-9.eE+-]+) [0-9.eE+-]+ [0-9.eE+-]+"')

  def patched(cfg, park_pos, park_quat):
    xml = orig(cfg, park_pos, park_quat)
    return pat.sub(lambda m: f'{m.group(1)}condim="6" friction="{m.group(2)} {torsional:g} {rolling:g}"', xml)

  scene_lib._model_xml = patched
  try:
    yield
  finally:
    scene_lib._model_xml = orig


@contextlib.contextmanager
def round_table_pairs(rolling: float = 0.002, torsional: float = 0.005, shapes=ROUND):
  """While active, scene.build_model adds an explicit <pair> condim 6 between each round slot's geoms and the
  table (friction mu mu torsional rolling rolling, the world's solref / solimp); every other contact of the round
  objects (other objects, pads) stays the dynamic condim-3 one. MuJoCo / MJX skip the dynamic pair of an explicit one."""
  orig = scene_lib._model_xml

  def patched(cfg, park_pos, park_quat):
    xml = orig(cfg, park_pos, park_quat)
    names = re.findall(r'<geom name="(slot\d+_part\d+)" type="mesh" mesh="(?:' + "|".join(shapes) + r')_part\d+"', xml)
    mu = max(cfg.object_friction, cfg.table_friction)
    pairs = "".join(f'\n    <pair geom1="{g}" geom2="table" condim="6" friction="{mu:g} {mu:g} {torsional:g} '
                    f'{rolling:g} {rolling:g}" solref="{cfg.solref}" solimp="{cfg.solimp}"/>' for g in names)
    return xml.replace("  <actuator>", f"  <contact>{pairs}\n  </contact>\n  <actuator>", 1) if names else xml

  scene_lib._model_xml = patched
  try:
    yield
  finally:
    scene_lib._model_xml = orig


def moving(layout, data, active, lin_thr, ang_thr):
  """(scalar bool) some active, in-workspace object is faster than lin_thr m/s or ang_thr rad/s."""
  v = data.qvel[layout.slot_dof_index()]
  lin = jnp.linalg.norm(v[:, :3], axis=-1)
  ang = jnp.linalg.norm(v[:, 3:], axis=-1)
  live = active & scene_lib.object_active(layout, data)
  return jnp.any(live & ((lin > lin_thr) | (ang > ang_thr)))


def settle_until_rest(mjx_model, data, layout, active, block=50, max_extra=600, lin_thr=0.05, ang_thr=1.0):
  """Steps ``block`` steps at a time while `moving`, at most ``max_extra`` steps. Returns (data, extra steps)."""
  def cond(c):
    d, n = c
    return (n < max_extra) & moving(layout, d, active, lin_thr, ang_thr)

  def body(c):
    d, n = c
    return scene_lib.settle(mjx_model, d, block, layout), n + block

  return jax.lax.while_loop(cond, body, (data, jnp.int32(0)))


class SettleEnv(env_lib.PushGraspEnv):
  """PushGraspEnv whose _start settles until rest after the fixed settling (a copy of _start plus 2 lines);
  records the extra steps in info["extra_settle_steps"]."""

  settle_kw: dict = {}

  def _start(self, pos, quat, slot_rgb, active, target):
    data = scene_lib.set_object_poses(self.layout, self._data0, pos, quat, active)
    data = scene_lib.settle(self.mjx_model, data, self.config.settle_steps, self.layout)
    data, extra = settle_until_rest(self.mjx_model, data, self.layout, active, **self.settle_kw)
    data, active = self._park_outside(data, active)
    obs = self.render(data, slot_rgb, active, target)
    ok = env_lib._finite(data)
    obs = jax.tree.map(lambda x: jnp.where(ok, x, 0.0), obs)
    zero = jnp.float32(0.0)
    info = {k: zero for k in env_lib.INFO_FLAGS}
    info.update(physics_ok=ok, num_actions=jnp.int32(0),
                contacts_saturated=jnp.asarray(scene_lib.contacts_saturated(data), jnp.float32),
                episode_return=zero, no_change_count=jnp.int32(0), extra_settle_steps=extra)
    return env_lib.EnvState(
        data=data, obs=obs, active=active, target_slot=target,
        slot_rgb=slot_rgb, reward=zero,
        done=~active[target] | ~info["physics_ok"],
        num_actions=jnp.int32(0), no_change_count=jnp.int32(0),
        episode_return=zero, info=info)


def paper_cfg(pool=("cube", "plank", "pillar", "cylinder", "cube", "plank", "pillar"), num_objects=7, res=32):
  from experiments import configs
  cfg = configs._paper_env()
  cfg = configs._set_path(cfg, ("scene", "object_pool"), tuple(pool), "x")
  cfg = configs._set_path(cfg, ("num_objects",), num_objects, "x")
  cfg = configs._set_path(cfg, ("heightmap", "resolution"), res, "x")
  return cfg


def make_world(variant: str, cfg, rolling=0.002, torsional=0.005, settle_kw=None):
  cls = SettleEnv if variant in ("settle", "both", "pair_settle") else env_lib.PushGraspEnv
  if variant in ("roll", "both"):
    with round_condim6(rolling, torsional):
      w = cls(cfg)
  elif variant in ("pair", "pair_settle"):
    with round_table_pairs(rolling, torsional):
      w = cls(cfg)
  else:
    w = cls(cfg)
  if settle_kw is not None:
    w.settle_kw = dict(settle_kw)
  return w
