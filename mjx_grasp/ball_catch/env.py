"""Ball catching world: a wheeled robot on a line and a thrown ball, simulated in MuJoCo MJX.

The paper (Takatsu, Goto & Shibata) used Open Dynamics Engine; here both bodies live in one MJX model:

* The robot is a 500 g body on a slide joint along world x. It cannot tip over because it has no rotational
  freedom; the wheel is modelled through its radius ``wheel_radius`` (m): a wheel torque tau (Nm) acts on the body
  as the force tau / wheel_radius (N). The motor is a MuJoCo ``motor`` actuator with gear 1 / wheel_radius and
  ``ctrlrange`` -1..1, so ``ctrl`` *is* the wheel torque in Nm and MuJoCo itself enforces the torque limit.
* The rolling resistance is a Coulomb-like torque of ``resistance_torque`` (0.1 Nm) opposing the wheel's motion,
  smoothed by ``tanh(v / resistance_smoothing)`` so that a robot at rest is not made to jitter. It enters through
  ``qfrc_applied`` (MJX has no joint friction loss without the constraint solver, which this model switches off).
* The external disturbance of the paper is given in Nm, so it is a torque on the wheel as well (force
  torque / wheel_radius), constant within a trial, also through ``qfrc_applied``.
* The ball (radius 0.11 m) moves on two slide joints (x and z) under gravity, so its flight is the real MJX
  integration of a ballistic body. It is launched from the launcher at world x = 0, z = 0 with speed
  ``launch_speed`` (29.4 m/s) at the steep angle that lands it ``landing_x`` metres away:
  sin(2 theta) = landing_x * g / v^2, theta > 45 deg (flight ~6 s, apex ~44 m).
* Nothing collides: every geom has contype = conaffinity = 0 and the constraint solver is disabled. A trial ends
  when the ball comes down through z = 0 (its landing); the robot's position at that instant is latched, so no
  ball-floor contact is needed. After landing the state keeps integrating but ``done`` is set and learners mask it.

Sensors (no velocities, as in the paper): the ball's horizontal position relative to the robot (m) and the ball's
height (m). The reward is r_max * exp(-(x_robot - target)^2 / (2 sigma^2)) every control step, where target is
the landing point (default) or the ball's current horizontal position (``target="ball"``).

All functions are pure and act on a single world; batch them with ``jax.vmap``. The env does not reset itself.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
from flax import struct
from mujoco import mjx

FORCE_MODES = ("none", "constant", "random")
RESISTANCE_MODELS = ("coulomb", "viscous")
TARGET_MODES = ("landing", "ball")


@dataclasses.dataclass(frozen=True)
class CatchEnvConfig:
  """Static settings of the ball-catching world.

  Attributes:
    timestep: simulation step (s); the paper's 0.01 s.
    control_period: simulation steps per network action (0.1 s at the default 10).
    robot_mass: robot mass (kg).
    wheel_radius: wheel radius (m) turning wheel torque into the driving force (our choice; 0.4 m gives
      2.5 N = 5 m/s^2 at 1 Nm, enough to cover the 20 m between the extreme start and landing points in a flight).
    max_torque: wheel torque limit (Nm).
    resistance: how the paper's "0.1 Nm resistance" acts: "coulomb" (a constant ``resistance_torque`` against
      the motion, tanh-smoothed) or "viscous" (``resistance_torque`` Nm per rad/s of wheel speed, i.e.
      resistance_torque * v / wheel_radius; at the defaults 1 Nm drives the robot to 4 m/s with a 0.8 s time
      constant, so the torque sets a speed rather than an acceleration).
    resistance_torque: the resistance (Nm for "coulomb", Nm s/rad for "viscous").
    resistance_smoothing: speed (m/s) over which the Coulomb resistance ramps up from zero (tanh).
    launch_speed: ball launch speed (m/s).
    gravity: gravitational acceleration (m/s^2).
    landing_range: (min, max) landing distance from the launcher (m), sampled uniformly per trial.
    start_origin: where start offsets are measured from (m from the launcher). The paper's test starts are
      -4..4 m; we read them relative to the centre of the landing range (12 m), which also fits the paper's
      sensor range for the ball's relative position (-19..14 m).
    start_range: (min, max) robot start offset from ``start_origin`` (m), uniform per trial during training.
    force_mode: "none", "constant" (force_magnitude Nm every trial) or "random" (uniform in
      [-force_magnitude, force_magnitude], drawn per trial).
    target: reward target, "landing" (the landing point) or "ball" (the ball's current x).
    max_control_steps: length of a trial in control steps; None = just long enough for the longest flight.
    physics_unroll: how many of a control period's MJX steps one loop iteration runs (``lax.scan``'s unroll).
      The same arithmetic either way. On an H100 unrolling the whole period gave +4 % at 65k-131k trials (the
      loop's launches and syncs are fewer); on the CPU it only multiplies compile time and memory (2: 3x,
      20: > 23 GB), so 1 is the default.
    lean_physics: carry only qpos, qvel and time through the control period's first ``control_period - 1`` MJX
      steps (each rebuilds its ``mjx.Data`` from the period's first) and the whole ``mjx.Data`` through the last
      one only. The same numbers (this model has no contacts or constraints, so nothing else carries over from
      step to step; tested), less memory traffic per step, but a second copy of ``mjx.step`` in the program:
      a GPU setting for large batches, off by default because it multiplies the CPU compile time by 2.6 (16 s -> 41 s
      on 2 cores, default catch config).
  """

  timestep: float = 0.01
  control_period: int = 10
  robot_mass: float = 0.5
  wheel_radius: float = 0.4
  max_torque: float = 1.0
  resistance: str = "coulomb"
  resistance_torque: float = 0.1
  resistance_smoothing: float = 0.05
  launch_speed: float = 29.4
  gravity: float = 9.8
  landing_range: tuple[float, float] = (8.0, 16.0)
  start_origin: float = 12.0
  start_range: tuple[float, float] = (-4.0, 4.0)
  force_mode: str = "none"
  target: str = "landing"
  max_control_steps: int | None = None
  physics_unroll: int = 1
  lean_physics: bool = False

  def __post_init__(self):
    if self.force_mode not in FORCE_MODES:
      raise ValueError(f"force_mode={self.force_mode!r} is unknown; use one of {FORCE_MODES}.")
    if self.resistance not in RESISTANCE_MODELS:
      raise ValueError(f"resistance={self.resistance!r} is unknown; use one of {RESISTANCE_MODELS}.")
    if self.target not in TARGET_MODES:
      raise ValueError(f"target={self.target!r} is unknown; use one of {TARGET_MODES}.")
    if self.control_period < 1:
      raise ValueError(f"control_period={self.control_period} must be >= 1 simulation step.")
    if not 1 <= self.physics_unroll <= self.control_period:
      raise ValueError(f"physics_unroll={self.physics_unroll} must be in [1, control_period="
                       f"{self.control_period}] (MJX steps per loop iteration).")
    if self.timestep <= 0 or self.wheel_radius <= 0 or self.robot_mass <= 0:
      raise ValueError("timestep, wheel_radius and robot_mass must be positive.")
    lo, hi = self.landing_range
    if not 0 < lo <= hi:
      raise ValueError(f"landing_range={self.landing_range} must satisfy 0 < min <= max.")
    if hi * self.gravity > self.launch_speed ** 2:
      raise ValueError(
          f"landing distance {hi} m is out of reach at launch_speed {self.launch_speed} m/s; "
          f"lower landing_range below {self.launch_speed ** 2 / self.gravity:.1f} m.")
    needed = math.ceil(self.max_flight_time() / self.control_dt) + 1
    if self.max_control_steps is not None and self.max_control_steps < needed:
      raise ValueError(
          f"max_control_steps={self.max_control_steps} ends trials before the ball lands; "
          f"use at least {needed} for control_period={self.control_period}.")

  @property
  def control_dt(self) -> float:
    return self.timestep * self.control_period

  @property
  def horizon(self) -> int:
    """Control steps per trial: the ball has landed by the last one."""
    if self.max_control_steps is not None:
      return self.max_control_steps
    return math.ceil(self.max_flight_time() / self.control_dt) + 1

  def max_flight_time(self) -> float:
    """Longest closed-form flight time over the landing range (the shortest landing flies highest)."""
    return flight_time(self.landing_range[0], self.launch_speed, self.gravity)


def launch_angle(landing_x, speed, gravity):
  """The steep launch angle (rad from horizontal) that lands the ball ``landing_x`` away."""
  return 0.5 * (jnp.pi - jnp.arcsin(landing_x * gravity / speed ** 2))


def flight_time(landing_x, speed=29.4, gravity=9.8):
  """Closed-form flight time (s) of the steep throw (float in, float out)."""
  theta = 0.5 * (math.pi - math.asin(landing_x * gravity / speed ** 2))
  return 2.0 * speed * math.sin(theta) / gravity


def apex_height(landing_x, speed=29.4, gravity=9.8):
  """Closed-form apex height (m) of the steep throw."""
  theta = 0.5 * (math.pi - math.asin(landing_x * gravity / speed ** 2))
  return (speed * math.sin(theta)) ** 2 / (2.0 * gravity)


@struct.dataclass
class CatchParams:
  """Traced world settings (vmappable): reward width and disturbance magnitude."""

  sigma: jax.Array | float = 2.0
  r_max: jax.Array | float = 0.09
  force_magnitude: jax.Array | float = 0.5


@struct.dataclass
class CatchState:
  """One world. ``data`` is the MJX state; the rest are scalars.

  Attributes:
    data: mjx.Data (qpos = [robot_x, ball_x, ball_z]).
    landing_x: where the ball will land (m), known to the env only (the reward), never observed.
    external_torque: the disturbance torque of this trial (Nm).
    landed: whether the ball has come down through z = 0.
    robot_x_at_landing: robot position latched at the landing instant (m); NaN before.
    reward: reward of the last control step.
    done: True from the control step in which the ball landed.
    step_count: control steps taken.
    applied_torque: the clipped wheel torque of the last control step (Nm).
  """

  data: mjx.Data
  landing_x: jax.Array
  external_torque: jax.Array
  landed: jax.Array
  robot_x_at_landing: jax.Array
  reward: jax.Array
  done: jax.Array
  step_count: jax.Array
  applied_torque: jax.Array


def build_model(cfg: CatchEnvConfig) -> mujoco.MjModel:
  """The MuJoCo model: robot on a slide joint and a ball on x/z slides, no collisions."""
  gear = 1.0 / cfg.wheel_radius
  xml = f"""
<mujoco model="ball_catch">
  <option timestep="{cfg.timestep}" gravity="0 0 {-cfg.gravity}" integrator="Euler">
    <flag contact="disable" constraint="disable"/>
  </option>
  <asset><material name="grey" rgba="0.6 0.6 0.6 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="40 2 0.1" material="grey" contype="0" conaffinity="0"/>
    <body name="robot" pos="0 0 {cfg.wheel_radius}">
      <joint name="robot_x" type="slide" axis="1 0 0" damping="0"/>
      <inertial pos="0 0 0" mass="{cfg.robot_mass}" diaginertia="1e-3 1e-3 1e-3"/>
      <geom name="chassis" type="box" size="0.3 0.2 0.1" pos="0 0 0.2" contype="0" conaffinity="0"
            mass="0"/>
      <geom name="wheel" type="cylinder" size="{cfg.wheel_radius} 0.05" euler="90 0 0" contype="0"
            conaffinity="0" mass="0"/>
    </body>
    <body name="ball" pos="0 0 0">
      <joint name="ball_x" type="slide" axis="1 0 0"/>
      <joint name="ball_z" type="slide" axis="0 0 1"/>
      <geom name="ball" type="sphere" size="0.11" mass="0.15" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="wheel_torque" joint="robot_x" gear="{gear}" ctrllimited="true"
           ctrlrange="{-cfg.max_torque} {cfg.max_torque}"/>
  </actuator>
</mujoco>
"""
  return mujoco.MjModel.from_xml_string(xml)


class CatchEnv:
  """Pure single-world functions of the ball-catching task (batch with ``jax.vmap``)."""

  # qpos / qvel addresses (fixed by build_model's joint order).
  ROBOT, BALL_X, BALL_Z = 0, 1, 2

  def __init__(self, cfg: CatchEnvConfig = CatchEnvConfig()):
    self.cfg = cfg
    self.mj_model = build_model(cfg)
    self.model = mjx.put_model(self.mj_model)
    self._data0 = mjx.make_data(self.model)

  # ---------------------------------------------------------------- reset
  def reset_to(self, start_offset, landing_x, external_torque) -> CatchState:
    """A trial with the robot at ``start_origin + start_offset`` and a throw landing at ``landing_x`` (m from the
    launcher); all may be traced."""
    cfg = self.cfg
    start_x = cfg.start_origin + jnp.asarray(start_offset, jnp.float32)
    landing_x = jnp.asarray(landing_x, jnp.float32)
    theta = launch_angle(landing_x, cfg.launch_speed, cfg.gravity)
    qvel = jnp.stack([0.0, cfg.launch_speed * jnp.cos(theta), cfg.launch_speed * jnp.sin(theta)])
    qpos = jnp.stack([start_x, 0.0, 0.0])
    data = self._data0.replace(qpos=qpos.astype(jnp.float32), qvel=qvel.astype(jnp.float32))
    data = mjx.forward(self.model, data)
    zero = jnp.zeros((), jnp.float32)
    return CatchState(
        data=data, landing_x=landing_x, external_torque=jnp.asarray(external_torque, jnp.float32),
        landed=jnp.zeros((), bool), robot_x_at_landing=jnp.full((), jnp.nan, jnp.float32),
        reward=zero, done=jnp.zeros((), bool), step_count=jnp.zeros((), jnp.int32), applied_torque=zero)

  def sample_external_torque(self, rng, force_magnitude):
    """Draws the trial's disturbance per ``cfg.force_mode``."""
    mode = self.cfg.force_mode
    if mode == "none":
      return jnp.zeros((), jnp.float32)
    if mode == "constant":
      return jnp.asarray(force_magnitude, jnp.float32)
    return jax.random.uniform(rng, (), jnp.float32, -1.0, 1.0) * force_magnitude

  def reset(self, rng, params: CatchParams = CatchParams()) -> CatchState:
    """A random trial: start and landing uniform over their ranges, disturbance per ``force_mode``."""
    k_start, k_land, k_force = jax.random.split(rng, 3)
    start = jax.random.uniform(k_start, (), jnp.float32, *self.cfg.start_range)
    landing = jax.random.uniform(k_land, (), jnp.float32, *self.cfg.landing_range)
    return self.reset_to(start, landing, self.sample_external_torque(k_force, params.force_magnitude))

  # ---------------------------------------------------------------- step
  def _physics_step(self, carry, _):
    data, torque, external, landed, x_land = carry
    cfg = self.cfg
    v = data.qvel[self.ROBOT]
    if cfg.resistance == "viscous":
      resistance = -cfg.resistance_torque * v / cfg.wheel_radius  # Nm per rad/s of wheel speed
    else:
      resistance = -cfg.resistance_torque * jnp.tanh(v / cfg.resistance_smoothing)
    qfrc = jnp.zeros_like(data.qfrc_applied).at[self.ROBOT].set(
        (external + resistance) / cfg.wheel_radius)
    data = data.replace(ctrl=torque[None], qfrc_applied=qfrc)
    z_before = data.qpos[self.BALL_Z]
    x_before = data.qpos[self.ROBOT]
    data = mjx.step(self.model, data)
    z_after = data.qpos[self.BALL_Z]
    lands_now = jnp.logical_and(~landed, jnp.logical_and(z_before > 0.0, z_after <= 0.0))
    # Interpolate the robot position to the instant the ball crossed z = 0 (within this 0.01 s step).
    frac = z_before / jnp.maximum(z_before - z_after, 1e-9)
    x_cross = x_before + frac * (data.qpos[self.ROBOT] - x_before)
    x_land = jnp.where(lands_now, x_cross, x_land)
    return (data, torque, external, landed | lands_now, x_land), None

  def _lean_physics_steps(self, carry, num_steps):
    """``num_steps`` of ``_physics_step`` carrying only (qpos, qvel, time) of the ``mjx.Data`` (see lean_physics)."""
    template, *rest = carry

    def lean_step(lean, _):
      qpos, qvel, time, *scalars = lean
      (data, *scalars), _ = self._physics_step(
          (template.replace(qpos=qpos, qvel=qvel, time=time), *scalars), None)
      return (data.qpos, data.qvel, data.time, *scalars), None

    (qpos, qvel, time, *rest), _ = jax.lax.scan(
        lean_step, (template.qpos, template.qvel, template.time, *rest), None, length=num_steps,
        unroll=min(self.cfg.physics_unroll, num_steps))
    return (template.replace(qpos=qpos, qvel=qvel, time=time), *rest)

  def step(self, state: CatchState, torque, params: CatchParams = CatchParams()) -> CatchState:
    """Applies the wheel ``torque`` (Nm, clipped to the limit) for one control period."""
    cfg = self.cfg
    torque = jnp.clip(jnp.asarray(torque, jnp.float32), -cfg.max_torque, cfg.max_torque)
    carry = (state.data, torque, state.external_torque, state.landed, state.robot_x_at_landing)
    if cfg.lean_physics and cfg.control_period > 1:
      carry = self._lean_physics_steps(carry, cfg.control_period - 1)
      carry, _ = self._physics_step(carry, None)
      data, _, _, landed, x_land = carry
    else:
      (data, _, _, landed, x_land), _ = jax.lax.scan(
          self._physics_step, carry, None, length=cfg.control_period, unroll=cfg.physics_unroll)
    state = state.replace(data=data, landed=landed, robot_x_at_landing=x_land, applied_torque=torque,
                          step_count=state.step_count + 1)
    return state.replace(reward=self.reward(state, params), done=landed)

  # ---------------------------------------------------------------- read-outs
  def robot_x(self, state: CatchState):
    return state.data.qpos[self.ROBOT]

  def ball_xz(self, state: CatchState):
    return state.data.qpos[self.BALL_X], state.data.qpos[self.BALL_Z]

  def observe(self, state: CatchState):
    """Raw sensor signals: (ball x - robot x, ball height), shape (2,). Height is floored at 0 after landing."""
    bx, bz = self.ball_xz(state)
    return jnp.stack([bx - self.robot_x(state), jnp.maximum(bz, 0.0)])

  def reward(self, state: CatchState, params: CatchParams):
    """Eq. 6: r_max * exp(-(x - target)^2 / (2 sigma^2)), target per ``cfg.target``."""
    x = jnp.where(state.landed, state.robot_x_at_landing, self.robot_x(state))
    target = state.landing_x if self.cfg.target == "landing" else self.ball_xz(state)[0]
    if self.cfg.target == "ball":
      target = jnp.where(state.landed, state.landing_x, target)
    return params.r_max * jnp.exp(-(x - target) ** 2 / (2.0 * params.sigma ** 2))
