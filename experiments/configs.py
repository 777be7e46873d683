"""Named training configs and ``--set key=value`` overrides (validated before any compile).

A ``RunConfig`` is a tree of frozen dataclasses: ``train`` (the static
``TrainConfig`` of the trainer, with the world's ``env`` and the ``network``
configs nested in it), ``hparams`` (the values that become the traced
``HParams``), and run-level settings (seed, checkpointing, evaluation).

Overrides use dotted paths into that tree, e.g.::

  --set train.num_scenes=4 --set hparams.learning_rate=3e-4 --set train.network.arch=resnet18

Short aliases exist for the common ones (``ALIASES``: ``lr``, ``gamma``, ``scenes``,
``iterations``, ``heightmap``, ...). Values are parsed as Python literals and
checked against the type of the field they replace.

Names: ``smoke`` (tiny, CPU test suite), ``cpu`` (a real small run on 2 cores),
``paper`` (= ``ours``: ResNet-50 + CAM, 224 x 224, the paper's hyper-parameters,
a GPU batch of scenes), and the baselines/ablations of the evaluation:
``grasping_only``, ``vpg_target``, ``git``, ``ablation_dense_no_attention``,
``ablation_neither``.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import operator
from typing import Any, Callable

from mjx_grasp.agents import dqn
from mjx_grasp.agents.replay import ReplayConfig


@dataclasses.dataclass(frozen=True)
class HParamsConfig:
  """Values of the traced ``dqn.HParams`` (see ``dqn.default_hparams`` for the defaults' sources).

  ``reward_weights``: overrides of the world's default reward weights, as a
  tuple of (name, value) pairs; () keeps ``env.default_reward_weights()``.
  """

  learning_rate: float = 1e-4
  momentum: float = 0.9
  weight_decay: float = 2e-5
  gamma: float = 0.5
  epsilon_start: float = 0.5
  epsilon_end: float = 0.1
  epsilon_decay: float = 0.9998
  huber_delta: float = 1.0
  target_tau: float = 0.005
  reward_weights: tuple = ()


@dataclasses.dataclass(frozen=True)
class RunConfig:
  """One training run.

  Attributes:
    name: config name (recorded in checkpoints and summaries).
    train: static trainer settings (``dqn.TrainConfig``).
    hparams: traced hyper-parameter values.
    seed: PRNG seed (paper: 1234).
    checkpoint_every: iterations between checkpoints (a multiple of
      ``train.iterations_per_chunk``).
    keep_checkpoints: how many of the newest checkpoints to keep.
    eval_iterations: actions per scene of the final greedy vs random-pixel
      comparison in ``summary.json`` (0 skips it).
    q_map_figures: scenes shown in the final Q-map figure (0 skips it).
  """

  name: str = "custom"
  train: dqn.TrainConfig = dqn.TrainConfig()
  hparams: HParamsConfig = HParamsConfig()
  seed: int = 1234
  checkpoint_every: int = 100
  keep_checkpoints: int = 3
  eval_iterations: int = 20
  q_map_figures: int = 4


ALIASES = {
    "lr": "hparams.learning_rate",
    "learning_rate": "hparams.learning_rate",
    "gamma": "hparams.gamma",
    "momentum": "hparams.momentum",
    "weight_decay": "hparams.weight_decay",
    "scenes": "train.num_scenes",
    "batch": "train.num_scenes",
    "iterations": "train.num_iterations",
    "chunk": "train.iterations_per_chunk",
    "heightmap": "train.env.heightmap.resolution",
    "arch": "train.network.arch",
    "replay": "train.replay.kind",
}


def _env_config(resolution: int, reward: str = "dense", **kw: Any) -> Any:
  """The world's EnvConfig with the fields the named configs set (imported lazily)."""
  from mjx_grasp.push_grasp import env as env_lib

  cfg = env_lib.EnvConfig()
  cfg = _set_path(cfg, ("heightmap", "resolution"), resolution, "train.env.heightmap.resolution")
  cfg = _set_path(cfg, ("reward", "variant"), reward, "train.env.reward.variant")
  for k, v in kw.items():
    cfg = _set_path(cfg, tuple(k.split(".")), v, f"train.env.{k}")
  return cfg


def _paper_net(**kw: Any) -> Any:
  """ResNet-50 Q-networks in bfloat16 (+ CAM unless ``cam=False``), two trunks unless ``shared_trunk=True``; ``kw``
  overrides (the baselines' DenseNet-121)."""
  from networks.q_maps import QNetConfig

  # 32 scenes (1,024 canvases of 320 x 320) per acting call, and 32 samples per learner microbatch below: all 256
  # scenes at once would hold tens of GB of ResNet-50 activations (see networks.chunks).
  return QNetConfig(**{"arch": "resnet50", "cam": True, "shared_trunk": False, "compute_dtype": "bfloat16",
                       "scenes_per_call": 32, **kw})


def _paper_env(reward: str = "dense", **kw: Any) -> Any:
  """The world of the paper-scale configs: 224 x 224 heightmaps, the block set, the 128 deepest contacts.

  MJX emits 4 contacts per candidate geom pair, touching or not (416 in the block set's scene, 360 in the 11 slots of
  four hard scenes), and its solver works on all of them. At most 62 touched at once in pushes and grasps on the
  densest hard scenes (docs/results/contact_cap_2026-12-22): keeping the 128 deepest leaves the physics as it is
  with the solver's matrices about 3x smaller, and the trainer reports any step that needed more.
  """
  return _env_config(224, reward, **{"scene.max_contacts": 128, **kw})


def _paper_train(**kw: Any) -> dqn.TrainConfig:
  base = dict(
      env=_paper_env(),
      network=_paper_net(),
      num_scenes=256,
      num_iterations=2500,
      iterations_per_chunk=25,
      replay=ReplayConfig(capacity=16384, kind="prioritised"),
      replay_batch=64,
      target_network="none",
      phases=((0, 3), (1250, 7)),
      # A rare physics blow-up is undone by the world and logged; thousands of scenes should not die of one.
      stop_on_physics_failure=False,
      # About a third of the episodes end per iteration: one round of B/2 fresh scenes usually covers them.
      reset_fraction=0.5,
      learner_microbatch=32,
  )
  base.update(kw)
  return dqn.TrainConfig(**base)


def smoke() -> RunConfig:
  """Tiny: 2 scenes, tiny net, 32 x 32 heightmaps, 4 iterations (CPU test suite)."""
  from networks.q_maps import QNetConfig

  # Box-only object pool: MJX compiles one collision function per distinct mesh pair, so a cube + plank scene
  # compiles in a fraction of the full block set's time (the CPU test suite's budget).
  train = dqn.TrainConfig(
      env=_env_config(32, **{"num_objects": 2, "scene.object_pool": ("cube", "plank"), "settle_steps": 150}),
      network=QNetConfig(arch="tiny", base_width=4, norm_groups=4, cam_reduction=2),
      # One iteration per chunk: XLA inlines a scan of length 1, and the loop-free chunk compiled in 84 s on the
      # 2-core CPU against 191 s for a scan of 2 (`bench --suite compile --config smoke --parts run_chunk --iters N`,
      # 2026-12-25); the suite's smoke training is mostly this compile.
      num_scenes=2, num_iterations=4, iterations_per_chunk=1,
      replay=ReplayConfig(capacity=16, kind="prioritised"), replay_batch=2,
      phases=((0, 1), (2, 2)),
      reset_fraction=0.5,  # one scene per round: the CPU suite exercises partial auto-reset rounds
  )
  # The greedy-vs-random summary runs through the compiled training chunk: no extra compile.
  return RunConfig(name="smoke", train=train, checkpoint_every=2, keep_checkpoints=2, eval_iterations=2,
                   q_map_figures=2)


def cpu() -> RunConfig:
  """A small real run for 2 CPU cores (~10 min): tiny net, 64 x 64 heightmaps, a few scenes."""
  from networks.q_maps import QNetConfig

  train = dqn.TrainConfig(
      # A small pool with one round shape: every distinct mesh pair costs MJX compile time (the whole block set
      # compiles for > 10 min on 2 cores) and every geom pair costs physics time (MJX has no broadphase: with the
      # arch's six boxes one iteration of 4 scenes took 17 s on 2 cores). The GPU configs use the full block set.
      env=_env_config(64, **{"num_objects": 4, "settle_steps": 200,
                             "scene.object_pool": ("cube", "cube", "plank", "cylinder")}),
      network=QNetConfig(arch="tiny", base_width=8, norm_groups=8, cam_reduction=4),
      # One iteration per chunk. It compiles in 139 s on the 2-core CPU against 376 s for a chunk of 10 (XLA inlines
      # a scan of length 1): for this run's 160 iterations `make train` took 9.2 min against 11.6 (2026-12-25,
      # README); the benchmark from one state ran 6.0 actions/s at chunks of 1 against 5.4 at chunks of 10.
      num_scenes=4, num_iterations=160, iterations_per_chunk=1,
      replay=ReplayConfig(capacity=1024, kind="prioritised"), replay_batch=4,
      phases=((0, 3), (80, 4)),
      stop_on_physics_failure=False,
      # ~1.5 of the 4 episodes end per iteration (measured), so one fresh scene per round resets fewest scenes.
      # Whether that is faster on CPU is not shown: a shared-machine benchmark gave 1.40 actions/s against 1.52
      # for reset_fraction=1.0, within its noise (README, "Push-grasp: how to use it", auto-reset).
      reset_fraction=0.25,
  )
  # A small net learns faster with a larger step than the ResNet-50's 1e-4; and fewer
  # actions per scene call for a faster epsilon decay (0.5 -> 0.1 over 160 actions).
  hp = HParamsConfig(learning_rate=1e-3, epsilon_decay=0.99)
  # 20 evaluation iterations per policy (80 actions each, and one more left out first: it runs training's last
  # choice, `common.evaluate_policies`), ~70 s for both policies on 2 cores. With 10 the random policy made only
  # 18 grasps and the measured gap shrank to 0.31 vs 0.17 grasp success (0.39 vs 0.08 with 20; both before the
  # first iteration was left out).
  return RunConfig(name="cpu", train=train, hparams=hp, checkpoint_every=40, eval_iterations=20)


def paper() -> RunConfig:
  """The paper's method on the GPU: ResNet-50 + CAM, dense reward, 224 x 224, the paper's hyper-parameters."""
  return RunConfig(name="paper", train=_paper_train(), checkpoint_every=250, eval_iterations=20)


def ours() -> RunConfig:
  return dataclasses.replace(paper(), name="ours")


def grasping_only() -> RunConfig:
  """Baseline: grasp Q-map only, never pushes (the same env and dense reward, so its grasp rewards are ours)."""
  return dataclasses.replace(paper(), name="grasping_only", train=_paper_train(grasping_only=True))


def vpg_target() -> RunConfig:
  """Baseline VPG-Target: VPG's networks (per primitive a DenseNet-121 on colour + target mask and one on depth),
  VPG's sparse reward."""
  train = _paper_train(env=_paper_env(reward="sparse"),
                       network=_paper_net(arch="densenet121", cam=False, streams="colour_depth"))
  return dataclasses.replace(paper(), name="vpg_target", train=train)


def git() -> RunConfig:
  """Baseline GIT-style: dense reward with GIT's own rules (0.5 for a grasp landing on the target, not the library's
  default of a neighbour grasped; 0.25 for a push through the target, moved or not), one DenseNet-121 shared by
  both primitives on colour + depth + target mask, GIT's 3x3 heads."""
  train = _paper_train(env=_paper_env(**{"reward.partial_grasp": "lands_on_target",
                                         "reward.touch_needs_change": False}),
                       network=_paper_net(arch="densenet121", cam=False, shared_trunk=True, head="git"))
  return dataclasses.replace(paper(), name="git", train=train)


def ablation_dense_no_attention() -> RunConfig:
  train = _paper_train(network=_paper_net(cam=False))
  return dataclasses.replace(paper(), name="ablation_dense_no_attention", train=train)


def ablation_neither() -> RunConfig:
  """Neither attention nor the dense reward (sparse VPG-Target reward)."""
  train = _paper_train(env=_paper_env(reward="sparse"), network=_paper_net(cam=False))
  return dataclasses.replace(paper(), name="ablation_neither", train=train)


CONFIGS: dict[str, Callable[[], RunConfig]] = {
    "smoke": smoke,
    "cpu": cpu,
    "paper": paper,
    "ours": ours,
    "grasping_only": grasping_only,
    "vpg_target": vpg_target,
    "git": git,
    "ablation_dense_no_attention": ablation_dense_no_attention,
    "ablation_neither": ablation_neither,
}


def _parse_value(text: str) -> Any:
  low = text.strip().lower()
  if low in ("true", "false"):
    return low == "true"
  if low in ("none", "null"):
    return None
  try:
    return ast.literal_eval(text)
  except (ValueError, SyntaxError):
    return text  # a bare string such as resnet18


def _coerce(old: Any, new: Any, key: str) -> Any:
  """Checks the override's type against the field's current value."""
  if old is None or new is None:
    return new
  if isinstance(old, bool):
    if not isinstance(new, bool):
      raise ValueError(f"--set {key}={new!r}: expected true or false")
    return new
  if isinstance(old, int):
    if isinstance(new, bool) or not (isinstance(new, int) or (isinstance(new, float) and new.is_integer())):
      raise ValueError(f"--set {key}={new!r}: expected an integer")
    return int(new)
  if isinstance(old, float):
    if isinstance(new, bool) or not isinstance(new, (int, float)):
      raise ValueError(f"--set {key}={new!r}: expected a number")
    return float(new)
  if isinstance(old, str):
    return str(new)
  if isinstance(old, tuple):
    if not isinstance(new, (tuple, list)):
      raise ValueError(f"--set {key}={new!r}: expected a tuple such as ((0, 3), (1250, 7))")
    return _to_tuple(new)
  if dataclasses.is_dataclass(old):
    raise ValueError(f"--set {key}: is a group of settings; set one of its fields: "
                     f"{[f.name for f in dataclasses.fields(old)]}")
  return new


def _to_tuple(x: Any) -> Any:
  return tuple(_to_tuple(v) for v in x) if isinstance(x, (tuple, list)) else x


def _set_path(node: Any, path: tuple[str, ...], value: Any, key: str) -> Any:
  if not dataclasses.is_dataclass(node):
    raise ValueError(f"unknown config key {key!r}: {type(node).__name__} has no fields")
  names = [f.name for f in dataclasses.fields(node)]
  head = path[0]
  if head not in names:
    raise ValueError(f"unknown config key {key!r}: {type(node).__name__} has no field {head!r}; "
                     f"valid fields: {names}")
  old = getattr(node, head)
  new = _coerce(old, value, key) if len(path) == 1 else _set_path(old, path[1:], value, key)
  try:
    return dataclasses.replace(node, **{head: new})
  except (ValueError, TypeError) as e:
    raise ValueError(f"--set {key}={value!r} is invalid: {e}") from e


def parse_overrides(items: list[str] | tuple[str, ...]) -> list[tuple[str, Any]]:
  """'key=value' strings -> [(dotted key, parsed value)] (aliases expanded)."""
  out = []
  for item in items:
    if "=" not in item:
      raise ValueError(f"override {item!r} must look like key=value, e.g. hparams.learning_rate=3e-4")
    key, text = item.split("=", 1)
    key = key.strip()
    out.append((ALIASES.get(key, key), _parse_value(text)))
  return out


def apply_overrides(cfg: RunConfig, overrides: list[tuple[str, Any]]) -> RunConfig:
  for key, value in overrides:
    cfg = _set_path(cfg, tuple(key.split(".")), value, key)
  return cfg


def validate(cfg: RunConfig, device_count: int | None = None) -> None:
  """All checks that can run before compiling; errors name the offending key."""
  import jax

  from mjx_grasp.agents import replay as _replay

  if device_count is None:
    device_count = jax.device_count()
  t = cfg.train
  try:
    dqn.validate_config(t, device_count)
  except ValueError as e:
    raise ValueError(f"train.{e}") from e
  h = cfg.hparams
  checks = [
      ("learning_rate", h.learning_rate > 0, "> 0"),
      ("momentum", 0 <= h.momentum < 1, "in [0, 1)"),
      ("weight_decay", h.weight_decay >= 0, ">= 0"),
      ("gamma", 0 <= h.gamma < 1, "in [0, 1)"),
      ("epsilon_start", 0 <= h.epsilon_start <= 1, "in [0, 1]"),
      ("epsilon_end", 0 <= h.epsilon_end <= 1, "in [0, 1]"),
      ("epsilon_decay", 0 <= h.epsilon_decay <= 1, "in [0, 1]"),
      ("huber_delta", h.huber_delta > 0, "> 0"),
      ("target_tau", 0 < h.target_tau <= 1, "in (0, 1]"),
  ]
  for name, ok, rule in checks:
    if not ok:
      raise ValueError(f"hparams.{name}={getattr(h, name)!r} is invalid: it must be {rule}")
  if getattr(t.env, "scenario_dir", ""):
    from mjx_grasp.push_grasp import scenarios as scenarios_lib

    try:
      scenarios_lib.scenario_bank(scenarios_lib.load_scenarios(t.env.scenario_dir), t.env.scene.object_pool,
                                  t.env.scene.workspace_size)
    except (ValueError, OSError) as e:
      raise ValueError(f"train.env.scenario_dir={t.env.scenario_dir!r} cannot be trained on: {e}") from e
  heightmap = getattr(t.env, "heightmap", None)
  if heightmap is not None:  # the world's pixel is known before it is built: fail here, not in make_train
    try:
      dqn.explore_radius_pixels(t.explore_radius, float(heightmap.pixel_size))
    except ValueError as e:
      raise ValueError(f"train.{e}") from e
  margin = getattr(t.env, "push_surface_margin", None)
  if t.explore_pushes_inward and margin is not None and t.explore_push_clearance < margin:
    raise ValueError(f"train.explore_push_clearance={t.explore_push_clearance} is below "
                     f"train.env.push_surface_margin={margin}: an inward exploratory push would start on top of "
                     f"the object it should run into; set train.explore_push_clearance >= {margin}")
  if not isinstance(t.replay, _replay.ReplayConfig):
    raise ValueError("train.replay must be a ReplayConfig")
  if cfg.checkpoint_every < 1 or cfg.checkpoint_every % t.iterations_per_chunk:
    raise ValueError(f"checkpoint_every={cfg.checkpoint_every} must be a positive multiple of "
                     f"train.iterations_per_chunk={t.iterations_per_chunk}")
  if cfg.keep_checkpoints < 1:
    raise ValueError(f"keep_checkpoints={cfg.keep_checkpoints} must be >= 1")
  if cfg.eval_iterations < 0 or cfg.q_map_figures < 0:
    raise ValueError("eval_iterations and q_map_figures must be >= 0")
  if t.network is not None and t.env is not None:
    from networks.q_maps import make_q_network

    size = _heightmap_size(t.env)
    try:
      make_q_network(t.network, size)
    except ValueError as e:
      raise ValueError(f"train.env.heightmap.resolution={size} does not fit train.network: {e}") from e
    if t.network.num_rotations != getattr(t.env, "num_rotations", t.network.num_rotations):
      raise ValueError(f"train.network.num_rotations={t.network.num_rotations} differs from the env's "
                       f"{t.env.num_rotations}; set both to the same value")


def _heightmap_size(env_cfg: Any) -> int:
  hm = getattr(env_cfg, "heightmap", None)
  return int(hm.resolution) if hm is not None else int(env_cfg.heightmap_size)


def get_config(name: str, overrides: list[str] | tuple[str, ...] = (), device_count: int | None = None) -> RunConfig:
  """The named config with ``key=value`` overrides applied and validated."""
  if name not in CONFIGS:
    raise ValueError(f"unknown config {name!r}; use one of {sorted(CONFIGS)}")
  cfg = apply_overrides(CONFIGS[name](), parse_overrides(overrides))
  validate(cfg, device_count)
  return cfg


def make_hparams(cfg: RunConfig, env: Any) -> dqn.HParams:
  """The traced HParams of a run: the config's values + the world's reward weights (with overrides)."""
  weights = env.default_reward_weights()
  for name, value in cfg.hparams.reward_weights:
    weights = _replace_weight(weights, name, value)
  values = {f.name: getattr(cfg.hparams, f.name) for f in dataclasses.fields(cfg.hparams) if f.name != "reward_weights"}
  return dqn.default_hparams(weights, **values)


def _replace_weight(weights: Any, name: str, value: float) -> Any:
  if isinstance(weights, dict):
    if name not in weights:
      raise ValueError(f"hparams.reward_weights: unknown weight {name!r}; known: {sorted(weights)}")
    return {**weights, name: value}
  if dataclasses.is_dataclass(weights):
    names = [f.name for f in dataclasses.fields(weights)]
    if name not in names:
      raise ValueError(f"hparams.reward_weights: unknown weight {name!r}; known: {names}")
    return dataclasses.replace(weights, **{name: value})
  if hasattr(weights, "replace") and hasattr(weights, name):
    return weights.replace(**{name: value})
  raise ValueError(f"hparams.reward_weights: cannot override {name!r} on {type(weights).__name__}")


MISSING = "<missing>"


def differences(stored: Any, current: Any, path: str = "", leaves: bool = False,
                same: Callable[[Any, Any], bool] = operator.eq) -> list[tuple[str, Any, Any]]:
  """(dotted key, stored value, current value) wherever two ``to_dict`` trees (as read back from JSON) differ; a
  key one side lacks has the value ``MISSING`` there (on the stored side: a setting added to the code after the
  run was written).

  ``same(a, b)`` says when two plain values are the same (default ``==``). With ``leaves``, a subtree that the other
  side lacks, or holds a plain value in place of, is listed leaf by leaf against ``MISSING`` (and the plain value at
  the subtree's own key) rather than whole: one key per setting, as ``experiments.compare`` lists them."""
  if leaves and isinstance(stored, dict) != isinstance(current, dict):
    if isinstance(stored, dict):
      head = [] if current is MISSING else [(path.rstrip("."), MISSING, current)]
      return head + differences(stored, {}, path, leaves, same)
    head = [] if stored is MISSING else [(path.rstrip("."), stored, MISSING)]
    return head + differences({}, current, path, leaves, same)
  if not (isinstance(stored, dict) and isinstance(current, dict)):
    return [] if same(stored, current) else [(path.rstrip("."), stored, current)]
  out = []
  for key in list(stored) + [k for k in current if k not in stored]:
    if leaves or (key in stored and key in current):
      out += differences(stored.get(key, MISSING), current.get(key, MISSING), f"{path}{key}.", leaves, same)
    else:
      out.append((f"{path}{key}", stored.get(key, MISSING), current.get(key, MISSING)))
  return out


# What the code did before a setting existed, where a named config now sets it otherwise: a stored run that lacks
# the key was trained this way, not with today's value (an old `vpg_target` had one joint trunk per network).
BEFORE_ADDED: dict[str, Any] = {"train.network.streams": "joint",
                                 # GIT's push-touch reward, the only one before the flag (c8046b7).
                                 "train.env.reward.touch_needs_change": False,
                                 # No aimed exploratory pushes before the option (1270ac1).
                                 "train.explore_target_pushes": 0.0,
                                 "train.explore_target_push_reach": 0.08}


def as_before_added(stored: Any) -> Any:
  """``stored`` (a `to_dict` tree of a `RunConfig`, as read back) with each `BEFORE_ADDED` setting it lacks set to
  the value the code had before the setting existed."""
  if not isinstance(stored, dict):
    return stored
  out = copy.deepcopy(stored)
  for key, value in BEFORE_ADDED.items():
    *parents, last = key.split(".")
    node = out
    for name in parents:
      node = node.get(name) if isinstance(node, dict) else None
    if isinstance(node, dict) and last not in node:
      node[last] = value
  return out


def added_since(stored: Any, current: Any) -> list[str]:
  """Dotted keys of ``current`` (a ``to_dict`` tree) that ``stored`` lacks: settings added to the code after the
  stored run was written (but for `BEFORE_ADDED`'s, whose old value is known)."""
  return [key for key, old, _ in differences(as_before_added(stored), current) if old is MISSING]


def changed_since(stored: Any, current: Any) -> list[tuple[str, Any, Any]]:
  """`differences` but for settings added to the code since ``stored`` was written (`added_since`): what makes a
  stored run another config's. A `BEFORE_ADDED` setting the stored run lacks counts with its old value."""
  return [d for d in differences(as_before_added(stored), current) if d[1] is not MISSING]


def to_dict(cfg: Any) -> Any:
  """JSON-friendly nested dict of a config tree."""
  if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
    return {"_type": type(cfg).__name__, **{f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}}
  if isinstance(cfg, (tuple, list)):
    return [to_dict(v) for v in cfg]
  if isinstance(cfg, (int, float, str, bool)) or cfg is None:
    return cfg
  return repr(cfg)
