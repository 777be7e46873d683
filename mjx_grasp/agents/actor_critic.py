"""Actor-critic trained by back-propagation through time, the learning rule of the ball-catching paper.

Per control step t (rlax naming: ``_tm1`` is the previous step):

* TD error        r_hat_t = r_t + gamma * V(x_t) - V(x_tm1)
* critic target   V_target(x_tm1) = V(x_tm1) + r_hat_t = r_t + gamma * V(x_t)
* actor target    a_target(x_tm1) = a(x_tm1) + alpha * r_hat_t * rnd_tm1
* loss            sum_t 0.5 (V_target - V)^2 + 0.5 (a_target - a)^2, targets under stop-gradient,
                  gradients by BPTT through the whole trial (or truncated every ``truncation`` steps).

Beyond the paper (``HParams.actor_lambda`` / ``critic_lambda``, 0 = the rule above exactly): r_hat_t in the actor's
and the critic's target can be replaced by the lambda-return advantage sum_k (gamma lambda)^k r_hat_t+k up to the
landing (see ``td_targets``); experiments.catch's default uses it for the actor (lambda = 1).

Exploration: rnd_t = noise(step) * e_t, e_t ~ Uniform(-0.5, 0.5) independent per control step (the paper's; the
optional AR(1) correlation ``HParams.noise_corr`` keeps the variance; measured here it made robots run away), with
noise(step) = noise_start * exp(ln(noise_end / noise_start) / noise_decay_steps * step) (2 -> 0.01 over 1e6 steps, the paper's schedule),
floored at noise_end. ``step`` counts simulation steps (0.01 s) experienced by one robot, so every environment of
the batch follows the paper's schedule for a single robot; the batch of environments gives each update the
gradient of ``num_envs`` trials (averaged), and the update is applied once per batch of trials.

Motor command: the actor's sigmoid output a in (0, 1) plus the noise maps linearly onto the wheel torque,
torque = max_torque * (2 (a + rnd) - 1), clipped to [-max_torque, max_torque] (a = 0.5 is no torque).

Trial end: a trial ends when the ball lands. The landed state is treated as absorbing with its last reward held,
V(x_T) := r_T / (1 - gamma), so the critic target of the landing step is r_T / (1 - gamma): a perfect catch is
worth r_max / (1 - gamma) = 0.9, the value the paper's r_max = 0.9 (1 - gamma) is chosen for.

Training is one jitted ``lax.scan`` over iterations (PureJaxRL style): ``make_train(config)`` returns
``train(rng, hparams) -> (TrainState, metrics)``; ``config`` is static, ``hparams`` a pytree, so seeds x settings
vmap into one compiled call.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mjx_grasp.ball_catch.env import CatchEnv, CatchEnvConfig, CatchParams
from networks.recurrent import ElmanActorCritic

NETWORKS = ("rnn", "ff")
OPTIMISERS = ("sgd", "adam")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """Static training settings (shapes and loop counts).

  Attributes:
    env: the world.
    network: "rnn" (Elman) or "ff" (recurrence removed).
    hidden: hidden units (per layer when ``separate``).
    separate: separate critic and actor hidden layers (see networks.recurrent); False = the paper's shared one.
    num_envs: trials run in parallel per update (one shared network).
    num_iterations: updates; each runs one trial in every environment.
    truncation: BPTT truncation in control steps (0 = through the whole trial).
    optimiser: "sgd" (the paper's plain gradient descent) or "adam".
    noise_start / noise_end / noise_decay_steps: the exploration schedule (steps = simulation steps of one robot).
      A higher ``noise_end`` (0.1 in experiments.catch's default settings; the paper's 0.01) also slows the decay
      and keeps the actor's credit alpha r_hat rnd, proportional to the noise, from vanishing late in training.
    max_grad_norm: global gradient-norm clip (0 = off).
    lr_anneal: scale every update by 1 - iteration / num_iterations (linear decay to 0, as PureJaxRL's
      anneal_lr). Without it, once the noise is small the actor's signal alpha r_hat rnd vanishes while the
      critic keeps moving the shared hidden layer, and the policy measured here drifts away (catch rate 31 % at
      noise 0.5 fell to 0 % at noise 0.01).
  """

  env: CatchEnvConfig = CatchEnvConfig()
  network: str = "rnn"
  hidden: int = 20
  separate: bool = False
  num_envs: int = 64
  num_iterations: int = 1000
  truncation: int = 0
  optimiser: str = "adam"
  noise_start: float = 2.0
  noise_end: float = 0.01
  noise_decay_steps: float = 1e6
  max_grad_norm: float = 0.0
  lr_anneal: bool = True

  def __post_init__(self):
    if self.network not in NETWORKS:
      raise ValueError(f"network={self.network!r} is unknown; use one of {NETWORKS}.")
    if self.optimiser not in OPTIMISERS:
      raise ValueError(f"optimiser={self.optimiser!r} is unknown; use one of {OPTIMISERS}.")
    for name in ("hidden", "num_envs", "num_iterations"):
      if getattr(self, name) < 1:
        raise ValueError(f"{name}={getattr(self, name)} must be >= 1.")
    if self.truncation < 0:
      raise ValueError(f"truncation={self.truncation} must be >= 0 (0 = full trial).")
    if not 0 < self.noise_end <= self.noise_start or self.noise_decay_steps <= 0:
      raise ValueError("need 0 < noise_end <= noise_start and noise_decay_steps > 0.")

  @property
  def sim_steps_per_iteration(self) -> int:
    """Simulation steps one robot experiences per update (one trial)."""
    return self.env.horizon * self.env.control_period

  @property
  def control_steps_per_iteration(self) -> int:
    """Control steps of the whole batch per update (masked post-landing steps included)."""
    return self.env.horizon * self.num_envs


@struct.dataclass
class HParams:
  """Traced settings: vmap these to sweep. r_max follows gamma: 0.9 (1 - gamma).

  Beyond the paper (defaults keep it exact): ``sigma_end_ratio`` narrows the reward over training (see
  ``env_params``); for the first ``critic_warmup`` updates only the critic learns, so the actor's credit
  alpha r_hat rnd comes from a critic that already predicts something. The exploration noise schedule starts
  after the warm-up (the actor gets the whole 2 -> 0.01 schedule), but the learning-rate anneal and Adam's step
  count run from update 0. ``actor_lambda`` / ``critic_lambda`` (0 = the paper's one-step TD error) spread the
  credit over the trial's later TD errors (see ``td_targets``).
  """

  lr: jax.Array | float = 1e-2
  alpha: jax.Array | float = 1.0
  gamma: jax.Array | float = 0.9
  sigma: jax.Array | float = 2.0
  force_magnitude: jax.Array | float = 0.5
  noise_corr: jax.Array | float = 0.0
  sigma_end_ratio: jax.Array | float = 1.0
  critic_warmup: jax.Array | float = 0.0
  actor_lambda: jax.Array | float = 0.0
  critic_lambda: jax.Array | float = 0.0

  def broadcast(self, n: int) -> "HParams":
    """Every setting as an (n,) float32 array (scalars repeated), ready for ``jax.vmap`` over n runs."""
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (n,)), self)

  def env_params(self, progress=0.0) -> CatchParams:
    """The world's parameters at ``progress`` = iteration / num_iterations of training (0 = start, the paper's).

    The reward width shrinks geometrically from ``sigma`` at progress 0 towards ``sigma * sigma_end_ratio`` at
    progress 1 (the last update sees the ratio to the power (N - 1) / N); 1.0 = constant, the paper's. A
    flat-topped sigma = 2 m reward barely tells a 0.5 m miss from a catch.
    """
    sigma = self.sigma * jnp.power(self.sigma_end_ratio, progress)
    return CatchParams(sigma=sigma, r_max=0.9 * (1.0 - self.gamma), force_magnitude=self.force_magnitude)


@struct.dataclass
class TrainState:
  params: Any
  opt_state: Any
  iteration: jax.Array
  rng: jax.Array


@struct.dataclass
class Trajectory:
  """One batch of trials, time-major (T = horizon, B = num_envs)."""

  signals: jax.Array       # (T + 1, B, 2) raw sensor signals x_0 .. x_T
  rnd: jax.Array           # (T, B) exploration noise added to the actor output
  reward: jax.Array        # (T, B) r_{t+1}, the reward after acting at t
  active: jax.Array        # (T, B) True while the ball was in the air when acting at t
  lands: jax.Array         # (T, B) True for the step in which the ball landed
  value: jax.Array         # (T + 1, B)
  actor: jax.Array         # (T + 1, B)
  torque: jax.Array        # (T, B) applied wheel torque (Nm)
  robot_x: jax.Array       # (T + 1, B)
  ball_x: jax.Array        # (T + 1, B)
  ball_z: jax.Array        # (T + 1, B)
  final: Any               # the CatchState after the last step


def noise_scale(config: TrainConfig, sim_step):
  """The paper's exploration schedule, floored at ``noise_end``."""
  rate = math.log(config.noise_end / config.noise_start) / config.noise_decay_steps
  return jnp.maximum(config.noise_start * jnp.exp(rate * sim_step), config.noise_end)


def torque_from_actor(actor, rnd, max_torque: float):
  """Wheel torque (Nm) from the sigmoid actor output plus noise: linear, 0.5 -> 0 Nm, clipped."""
  return jnp.clip(max_torque * (2.0 * (actor + rnd) - 1.0), -max_torque, max_torque)


def make_network(config: TrainConfig) -> ElmanActorCritic:
  return ElmanActorCritic(hidden=config.hidden, recurrent=config.network == "rnn", separate=config.separate)


def unroll(network: ElmanActorCritic, params, signals, truncation: int = 0):
  """Runs the network over a (T, B, 2) signal sequence from a zero context; returns (values, actors), (T, B).

  ``truncation`` > 0 cuts the gradient through the context every ``truncation`` steps (truncated BPTT).
  """
  h0 = network.initial_hidden(signals.shape[1:-1])

  def body(carry, inp):
    h_tm1, t = carry
    if truncation > 0:
      h_tm1 = jnp.where(t % truncation == 0, jax.lax.stop_gradient(h_tm1), h_tm1)
    h_t, v_t, a_t = network.apply(params, h_tm1, inp)
    return (h_t, t + 1), (v_t, a_t)

  _, (values, actors) = jax.lax.scan(body, (h0, jnp.zeros((), jnp.int32)), signals)
  return values, actors


def td_targets(values, actors, reward, rnd, lands, gamma, alpha, actor_lambda=0.0, critic_lambda=0.0):
  """Critic and actor targets of the paper's rule (no gradient through them) and the TD error.

  Args:
    values, actors: (T + 1, B) V(x_t), a(x_t) for t = 0..T.
    reward: (T, B) r_{t+1}; rnd: (T, B) noise used at t; lands: (T, B) landing step flags.
    actor_lambda, critic_lambda: beyond the paper (0 = its one-step rule, exactly). The TD error in the actor's
      credit alpha r_hat_t rnd_t and in the critic's target is replaced by the lambda-weighted sum of the trial's
      later TD errors, sum_k (gamma lambda)^k r_hat_t+k (GAE; lambda = 1 is the Monte-Carlo return minus V).
      A noise kick changes the robot's velocity far more than its next position, so its payoff shows up over the
      following steps; the one-step r_hat_t only sees it if the critic already encodes velocity in the context.
      The sum stops at the landing step.
  Returns:
    (v_target (T, B), a_target (T, B), td_error (T, B)); td_error is the one-step r_hat_t.
  """
  v_tm1, v_t = values[:-1], values[1:]
  # The landed state is absorbing with its reward held: V(x_T) = r_T / (1 - gamma).
  v_next = jnp.where(lands, reward / (1.0 - gamma), v_t)
  td_error = reward + gamma * v_next - v_tm1
  cont = 1.0 - lands.astype(td_error.dtype)  # the sum over later steps stops at the landing step

  # Both lambda sums in one reverse scan (one loop on the update's path, not two).
  lams = jnp.stack([jnp.asarray(critic_lambda, td_error.dtype), jnp.asarray(actor_lambda, td_error.dtype)])
  lams = lams.reshape((2,) + (1,) * (td_error.ndim - 1))

  def body(acc, inp):
    td, c = inp
    acc = td + gamma * lams * c * acc
    return acc, (acc[0], acc[1])

  acc0 = jnp.zeros((2,) + td_error.shape[1:], td_error.dtype)
  _, (critic_adv, actor_adv) = jax.lax.scan(body, acc0, (td_error, cont), reverse=True)
  v_target = jax.lax.stop_gradient(v_tm1 + critic_adv)
  a_target = jax.lax.stop_gradient(actors[:-1] + alpha * actor_adv * rnd)
  return v_target, a_target, jax.lax.stop_gradient(td_error)


def actor_critic_loss(network, params, traj: Trajectory, gamma, alpha, truncation: int = 0, actor_weight=1.0,
                      actor_lambda=0.0, critic_lambda=0.0):
  """Squared error to the stop-gradient targets, summed over the trial, averaged over trials (BPTT).

  ``actor_weight`` scales the actor's term (0 during a critic-only warm-up)."""
  values, actors = unroll(network, params, traj.signals, truncation)
  v_target, a_target, td_error = td_targets(values, actors, traj.reward, traj.rnd, traj.lands, gamma, alpha,
                                            actor_lambda, critic_lambda)
  mask = traj.active.astype(jnp.float32)
  critic = 0.5 * jnp.sum(mask * (v_target - values[:-1]) ** 2, axis=0)
  actor = 0.5 * jnp.sum(mask * (a_target - actors[:-1]) ** 2, axis=0)
  loss = jnp.mean(critic + actor_weight * actor)
  aux = {"critic_loss": jnp.mean(critic), "actor_loss": jnp.mean(actor),
         "td_abs": jnp.sum(mask * jnp.abs(td_error)) / jnp.maximum(jnp.sum(mask), 1.0)}
  return loss, aux


def rollout(env: CatchEnv, network: ElmanActorCritic, params, state0, rng, noise, env_params: CatchParams,
            noise_corr=0.0):
  """Runs a batch of trials with the current network (no gradient), recording what the update needs.

  Args:
    state0: batched CatchState (B,). noise: scalar noise scale (0 = greedy evaluation).
    noise_corr: AR(1) coefficient of the exploration noise between control steps (0 = white, the paper's).
  """
  horizon = env.cfg.horizon
  max_torque = env.cfg.max_torque
  batch = state0.landing_x.shape[0]
  observe = jax.vmap(env.observe)
  step = jax.vmap(env.step, in_axes=(0, 0, None))

  rho = jnp.asarray(noise_corr, jnp.float32)
  keep = jnp.sqrt(1.0 - rho ** 2)

  def body(carry, rng_t):
    state, h_tm1, e_tm1 = carry
    signals = observe(state)
    h_t, v_t, a_t = network.apply(params, h_tm1, signals)
    # AR(1) noise with the variance of U(-0.5, 0.5) at every step; rho = 0 is the paper's white noise.
    e_t = rho * e_tm1 + keep * jax.random.uniform(rng_t, (batch,), jnp.float32, -0.5, 0.5)
    rnd = noise * e_t
    torque = torque_from_actor(a_t, rnd, max_torque)
    was_active = ~state.done
    bx, bz = jax.vmap(env.ball_xz)(state)
    robot = jax.vmap(env.robot_x)(state)
    state = step(state, torque, env_params)
    out = (signals, rnd, state.reward, was_active, was_active & state.done, v_t, a_t, torque, robot, bx, bz)
    return (state, h_t, e_t), out

  h0 = network.initial_hidden((batch,))
  rng, k_e0 = jax.random.split(rng)
  e0 = jax.random.uniform(k_e0, (batch,), jnp.float32, -0.5, 0.5)
  (final, h_T, _), seq = jax.lax.scan(body, (state0, h0, e0), jax.random.split(rng, horizon))
  signals, rnd, reward, active, lands, values, actors, torque, robot, bx, bz = seq
  signals_T = observe(final)
  _, v_T, a_T = network.apply(params, h_T, signals_T)
  bx_T, bz_T = jax.vmap(env.ball_xz)(final)
  cat = lambda xs, x: jnp.concatenate([xs, x[None]], axis=0)
  return Trajectory(
      signals=cat(signals, signals_T), rnd=rnd, reward=reward, active=active, lands=lands,
      value=cat(values, v_T), actor=cat(actors, a_T), torque=torque,
      robot_x=cat(robot, jax.vmap(env.robot_x)(final)), ball_x=cat(bx, bx_T), ball_z=cat(bz, bz_T), final=final)


def make_optimiser(config: TrainConfig, lr) -> optax.GradientTransformation:
  base = optax.sgd(lr) if config.optimiser == "sgd" else optax.adam(lr)
  if config.max_grad_norm > 0:
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), base)
  return base


def catch_stats(final, catch_radius: float):
  """Per-trial |robot - landing point| at landing and catch flags."""
  err = jnp.abs(final.robot_x_at_landing - final.landing_x)
  return err, err <= catch_radius


def make_train(config: TrainConfig, catch_radius: float = 0.5):
  """Builds the jittable trainer.

  Returns:
    ``train(rng, hparams) -> (TrainState, metrics)`` (metrics: dict of (num_iterations,) arrays), with attributes
    ``init(rng, hparams) -> TrainState``, ``update(state, hparams) -> (state, metrics)`` (one iteration) and
    ``run(state, hparams, n) -> (state, metrics)`` (n iterations, n static), so command lines can report progress
    between chunks with the same compiled update.
  """
  env = CatchEnv(config.env)
  network = make_network(config)
  reset = jax.vmap(env.reset, in_axes=(0, None))

  def init(rng, hparams: HParams) -> TrainState:
    rng, k_init = jax.random.split(rng)
    params = network.init(k_init, network.initial_hidden(), jnp.zeros((2,), jnp.float32))
    opt_state = make_optimiser(config, hparams.lr).init(params)
    return TrainState(params=params, opt_state=opt_state, iteration=jnp.zeros((), jnp.int32), rng=rng)

  def update(ts: TrainState, hparams: HParams):
    rng, k_reset, k_noise = jax.random.split(ts.rng, 3)
    iteration = ts.iteration.astype(jnp.float32)
    env_params = hparams.env_params(iteration / config.num_iterations)
    # The noise schedule counts the actor's updates: it waits for the end of a critic-only warm-up.
    actor_iteration = jnp.maximum(iteration - hparams.critic_warmup, 0.0)
    noise = noise_scale(config, actor_iteration * config.sim_steps_per_iteration)
    state0 = reset(jax.random.split(k_reset, config.num_envs), env_params)
    traj = rollout(env, network, ts.params, state0, k_noise, noise, env_params, hparams.noise_corr)
    actor_weight = (iteration >= hparams.critic_warmup).astype(jnp.float32)
    grad_fn = jax.grad(lambda p: actor_critic_loss(network, p, traj, hparams.gamma, hparams.alpha,
                                                   config.truncation, actor_weight, hparams.actor_lambda,
                                                   hparams.critic_lambda), has_aux=True)
    grads, aux = grad_fn(ts.params)
    optimiser = make_optimiser(config, hparams.lr)
    updates, opt_state = optimiser.update(grads, ts.opt_state, ts.params)
    if config.lr_anneal:
      frac = 1.0 - iteration / config.num_iterations
      updates = jax.tree_util.tree_map(lambda u: u * frac, updates)
    params = optax.apply_updates(ts.params, updates)
    err, caught = catch_stats(traj.final, catch_radius)
    mask = traj.active.astype(jnp.float32)
    metrics = {
        "reward": jnp.sum(mask * traj.reward) / jnp.sum(mask),
        "value": jnp.sum(mask * traj.value[:-1]) / jnp.sum(mask),
        "catch_rate": jnp.mean(caught.astype(jnp.float32)),
        "abs_error_m": jnp.mean(err),
        "noise": noise,
        "sigma": jnp.asarray(env_params.sigma, jnp.float32),
        "actor_weight": actor_weight,
        **aux,
    }
    return TrainState(params=params, opt_state=opt_state, iteration=ts.iteration + 1, rng=rng), metrics

  def run(ts: TrainState, hparams: HParams, num: int):
    return jax.lax.scan(lambda s, _: update(s, hparams), ts, None, length=num)

  def train(rng, hparams: HParams):
    return run(init(rng, hparams), hparams, config.num_iterations)

  train.init, train.update, train.run = init, update, run
  train.env, train.network = env, network
  return train


# ------------------------------------------------------------------------------------------------ evaluation
def evaluate_grid(env: CatchEnv, network: ElmanActorCritic, params, starts, landings, external_torque,
                  catch_radius: float = 0.5, env_params: CatchParams | None = None):
  """Greedy (noise-free) trials on the grid starts x landings with a fixed disturbance torque.

  Returns a dict of (S, L) arrays: abs_error_m, caught, plus the full Trajectory (time-major, batch S * L).
  """
  env_params = CatchParams() if env_params is None else env_params
  starts = jnp.asarray(starts, jnp.float32)
  landings = jnp.asarray(landings, jnp.float32)
  s_grid, l_grid = jnp.meshgrid(starts, landings, indexing="ij")
  state0 = jax.vmap(env.reset_to, in_axes=(0, 0, None))(s_grid.ravel(), l_grid.ravel(),
                                                         jnp.asarray(external_torque, jnp.float32))
  traj = rollout(env, network, params, state0, jax.random.PRNGKey(0), 0.0, env_params)
  err, caught = catch_stats(traj.final, catch_radius)
  shape = s_grid.shape
  return {"abs_error_m": err.reshape(shape), "caught": caught.reshape(shape), "trajectory": traj}


def run_chunks(run: Callable, state, total: int, chunk: int, callback=None, time_axis: int = 0):
  """Calls ``run(state, n) -> (state, metrics)`` in chunks of ``chunk`` iterations and ``callback(done, metrics)``
  after each, so a command line reports progress; ``time_axis`` is the iteration axis of the metrics (1 when
  seeds are vmapped). Keep ``total`` a multiple of ``chunk`` to compile once.
  """
  history = []
  done = 0
  while done < total:
    n = min(chunk, total - done)
    state, metrics = run(state, n)
    metrics = jax.device_get(metrics)
    done += n
    history.append(metrics)
    if callback is not None:
      callback(done, metrics)
  merged = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs, axis=time_axis), *history)
  return state, merged
