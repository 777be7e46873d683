"""Ball catching: physics against closed forms, torque limits, input code, BPTT gradients, learning, seeds, CLI."""

from __future__ import annotations

import functools
import json
import math

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_grasp.agents import actor_critic as ac
from mjx_grasp.ball_catch.encoding import LocalisedCodeConfig, localise, unit_centres
from mjx_grasp.ball_catch.env import CatchEnv, CatchEnvConfig, CatchParams, apex_height, flight_time
from networks.recurrent import ElmanActorCritic


@pytest.fixture(scope="module")
def fine_env():
  """One simulation step per control step, to resolve the flight at 0.01 s."""
  return CatchEnv(CatchEnvConfig(control_period=1))


def test_ballistic_flight_matches_closed_form(fine_env):
  env = fine_env
  landing, start = 12.0, 1.5
  steps = 650

  @jax.jit
  def fly():
    def body(s, _):
      s = env.step(s, 0.0)
      return s, (*env.ball_xz(s), s.done)
    s0 = env.reset_to(start, landing, 0.0)
    return jax.lax.scan(body, s0, None, length=steps)

  final, (x, z, done) = jax.device_get(fly())
  dt = env.cfg.timestep
  t_flight = flight_time(landing)
  z_apex = apex_height(landing)
  assert 5.9 < t_flight < 6.1 and 43.0 < z_apex < 45.0  # the spec's ~6 s and ~44 m
  # Semi-implicit Euler lags the exact parabola by g dt t / 2 (< 0.3 m here): that is the tolerance.
  assert abs(z.max() - z_apex) <= 0.5 * 9.8 * dt * t_flight / 2 + 1e-3
  landed_at = (np.argmax(done) + 1) * dt
  assert abs(landed_at - t_flight) <= 2 * dt
  assert abs(float(x[np.argmax(done)]) - landing) < 0.05  # lands where aimed (to one step of travel)
  # No torque, no force: the robot stays where it started and its landing position is latched there.
  assert abs(float(final.robot_x_at_landing) - (env.cfg.start_origin + start)) < 1e-4


def test_config_errors_name_the_fix():
  with pytest.raises(ValueError, match="force_mode"):
    CatchEnvConfig(force_mode="wind")
  with pytest.raises(ValueError, match="max_control_steps"):
    CatchEnvConfig(max_control_steps=10)
  with pytest.raises(ValueError, match="out of reach"):
    CatchEnvConfig(landing_range=(8.0, 100.0))
  with pytest.raises(ValueError, match="physics_unroll"):
    CatchEnvConfig(control_period=4, physics_unroll=5)


def test_unrolled_and_lean_physics_are_the_same_simulation():
  """``physics_unroll`` and ``lean_physics`` change how the loop is compiled, not what it computes."""
  def control_steps(**kw):
    env = CatchEnv(CatchEnvConfig(control_period=4, **kw))
    s = env.reset_to(1.0, 12.0, 0.3)
    for torque in (0.7, -1.0, 0.2):  # three periods: the lean loop's state must carry over between them
      s = env.step(s, torque)
    return (env.robot_x(s), s.data.qvel, s.data.time, s.data.qfrc_actuator, s.data.xpos, *env.ball_xz(s),
            s.reward, s.landed)
  reference = jax.jit(lambda: control_steps())()
  for kw in (dict(physics_unroll=4), dict(lean_physics=True), dict(lean_physics=True, physics_unroll=4)):
    for a, b in zip(reference, jax.jit(lambda: control_steps(**kw))()):
      np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7, err_msg=str(kw))


def test_torque_limits_hold(fine_env):
  env = fine_env
  r, m = env.cfg.wheel_radius, env.cfg.robot_mass

  @jax.jit
  def push(torque, external):
    s = env.reset_to(0.0, 12.0, external)
    def body(s, _):
      return env.step(s, torque), None
    s, _ = jax.lax.scan(body, s, None, length=50)
    return s.applied_torque, s.data.qfrc_actuator[env.ROBOT], s.data.qvel[env.ROBOT]

  for cmd in (5.0, -7.0, 0.3):
    applied, force, v = jax.device_get(push(cmd, 0.0))
    expected = float(np.clip(cmd, -1.0, 1.0))
    assert applied == pytest.approx(expected)
    assert force == pytest.approx(expected / r, rel=1e-5)  # force on the robot = torque / wheel radius
    # 0.5 s from rest: (drive - resistance) / m * t, resistance 0.1 Nm opposing the motion.
    net = (expected - math.copysign(env.cfg.resistance_torque, expected)) / r
    assert v == pytest.approx(net / m * 0.5, rel=0.05)  # 5 %: the tanh ramp of the resistance near v = 0
  # The external torque is a wheel torque too: 0.5 Nm alone moves the robot like a 0.5 Nm motor command.
  _, _, v_ext = jax.device_get(push(0.0, 0.5))
  assert v_ext == pytest.approx((0.5 - 0.1) / r / m * 0.5, rel=0.03)
  # The agent's mapping from the sigmoid output (+ any noise) never leaves the limit.
  a = jnp.linspace(0.0, 1.0, 11)
  for rnd in (-3.0, 0.0, 3.0):
    t = ac.torque_from_actor(a, rnd, 1.0)
    assert float(jnp.max(jnp.abs(t))) <= 1.0
  assert float(ac.torque_from_actor(0.5, 0.0, 1.0)) == 0.0


def test_localised_code_peaks_at_the_right_unit():
  cfg = LocalisedCodeConfig()
  for signal, (lo, hi) in enumerate(cfg.ranges):
    centres = np.asarray(unit_centres(lo, hi, cfg.units_per_signal))
    for k in (0, 3, 11, 19):
      values = np.array([(lo + hi) / 2, (lo + hi) / 2], np.float32)
      toward = 1 if k < 19 else -1  # the neighbour the value leans to
      values[signal] = centres[k] + toward * 0.2 * (centres[1] - centres[0])  # nearer unit k than k +- 1
      code = np.asarray(localise(values, cfg))
      part = code[signal * 20:(signal + 1) * 20]
      assert int(np.argmax(part)) == k
      assert part[k] > 0.9 and 0.3 < part[k + toward] < part[k]  # overlapping neighbours respond
  below = np.asarray(localise(np.array([-100.0, 100.0]), cfg))
  assert np.argmax(below[:20]) == 0 and np.argmax(below[20:]) == 19  # out of range -> edge units
  with pytest.raises(ValueError, match="signals"):
    localise(np.zeros(3), cfg)


def _tiny_problem(recurrent=True):
  net = ElmanActorCritic(hidden=3, recurrent=recurrent)
  params = net.init(jax.random.PRNGKey(1), net.initial_hidden(), jnp.zeros((2,)))
  k = jax.random.split(jax.random.PRNGKey(2), 4)
  T, B = 5, 2
  signals = jnp.stack([jax.random.uniform(k[0], (T + 1, B), minval=-10, maxval=10),
                       jax.random.uniform(k[1], (T + 1, B), minval=0, maxval=40)], -1)
  lands = jnp.zeros((T, B), bool).at[T - 1].set(True)
  traj = ac.Trajectory(signals=signals, rnd=jax.random.uniform(k[2], (T, B), minval=-0.5, maxval=0.5),
                       reward=jax.random.uniform(k[3], (T, B)) * 0.09, active=jnp.ones((T, B), bool), lands=lands,
                       value=None, actor=None, torque=None, robot_x=None, ball_x=None, ball_z=None, final=None)
  return net, params, traj


def test_bptt_gradient_matches_finite_differences():
  net, params, traj = _tiny_problem()
  gamma, alpha = 0.9, 3.0
  grads, _ = jax.grad(lambda p: ac.actor_critic_loss(net, p, traj, gamma, alpha), has_aux=True)(params)
  # The rule's targets are fixed at the current weights; finite differences must hold them fixed too.
  values0, actors0 = ac.unroll(net, params, traj.signals)
  v_tgt, a_tgt, _ = ac.td_targets(values0, actors0, traj.reward, traj.rnd, traj.lands, gamma, alpha)

  @jax.jit
  def fixed_target_loss(p):
    v, a = ac.unroll(net, p, traj.signals)
    return jnp.mean(0.5 * jnp.sum((v_tgt - v[:-1]) ** 2 + (a_tgt - a[:-1]) ** 2, axis=0))

  flat, unravel = jax.flatten_util.ravel_pytree(params)
  g_flat, _ = jax.flatten_util.ravel_pytree(grads)
  eps = 1e-2
  rng = np.random.default_rng(0)
  names = [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(params)[0]]
  assert any("context" in n for n in names)
  for i in rng.choice(flat.size, size=12, replace=False):
    e = jnp.zeros_like(flat).at[i].set(eps)
    fd = (fixed_target_loss(unravel(flat + e)) - fixed_target_loss(unravel(flat - e))) / (2 * eps)
    assert float(g_flat[i]) == pytest.approx(float(fd), rel=3e-2, abs=2e-5), f"parameter {i}"
  # The gradient flows back through time: cutting it every step changes the context weights' gradient.
  g_trunc, _ = jax.grad(lambda p: ac.actor_critic_loss(net, p, traj, gamma, alpha, truncation=1),
                        has_aux=True)(params)
  ctx = grads["params"]["context"]["kernel"]
  assert float(jnp.max(jnp.abs(ctx))) > 0
  assert not np.allclose(np.asarray(ctx), np.asarray(g_trunc["params"]["context"]["kernel"]))
  # The feed-forward twin has no context weights at all.
  ff, ff_params, _ = _tiny_problem(recurrent=False)
  assert "context" not in ff_params["params"]


def test_separate_hidden_layers_shapes_and_gradients():
  """``separate=True``: critic and actor own a hidden layer each; each output's loss reaches only its own layer."""
  net = ElmanActorCritic(hidden=3, separate=True)
  h0 = net.initial_hidden((2,))
  assert h0.shape == (2, 6)
  params = net.init(jax.random.PRNGKey(1), net.initial_hidden(), jnp.zeros((2,)))
  p = params["params"]
  assert p["critic_input"]["kernel"].shape == (40, 3) and p["actor_context"]["kernel"].shape == (3, 3)
  assert p["critic_output"]["kernel"].shape == (3, 1) and "output" not in p
  signals = jnp.stack([jnp.linspace(-10, 10, 6), jnp.linspace(0, 40, 6)], -1)[:, None, :]  # (T=6, B=1, 2)
  values, actors = ac.unroll(net, params, signals)
  assert values.shape == actors.shape == (6, 1)
  # Same starting outputs as the shared network: pessimistic critic, zero-torque actor (up to the hidden weights).
  assert abs(float(actors[0, 0]) - 0.5) < 0.3 and float(values[0, 0]) < 0.5
  g_v = jax.grad(lambda q: jnp.sum(ac.unroll(net, q, signals)[0]))(params)["params"]
  g_a = jax.grad(lambda q: jnp.sum(ac.unroll(net, q, signals)[1]))(params)["params"]
  for name in ("critic_input", "critic_context", "critic_output"):
    assert float(jnp.max(jnp.abs(g_v[name]["kernel"]))) > 0 and float(jnp.max(jnp.abs(g_a[name]["kernel"]))) == 0
  for name in ("actor_input", "actor_context", "actor_output"):
    assert float(jnp.max(jnp.abs(g_a[name]["kernel"]))) > 0 and float(jnp.max(jnp.abs(g_v[name]["kernel"]))) == 0
  # Feed-forward twin of the separate net: no context weights in either layer.
  ff = ElmanActorCritic(hidden=3, separate=True, recurrent=False)
  ff_p = ff.init(jax.random.PRNGKey(1), ff.initial_hidden(), jnp.zeros((2,)))["params"]
  assert not any("context" in k for k in ff_p)
  # The trainer builds it from its config.
  assert ac.make_network(ac.TrainConfig(separate=True)).separate


def test_td_targets_are_the_papers_rule():
  values = jnp.array([[0.2], [0.5], [0.4]])
  actors = jnp.array([[0.6], [0.3], [0.1]])
  reward = jnp.array([[0.05], [0.08]])
  rnd = jnp.array([[0.1], [-0.2]])
  lands = jnp.array([[False], [True]])
  v_t, a_t, td = ac.td_targets(values, actors, reward, rnd, lands, 0.9, 2.0)
  assert float(td[0, 0]) == pytest.approx(0.05 + 0.9 * 0.5 - 0.2)
  assert float(v_t[0, 0]) == pytest.approx(0.05 + 0.9 * 0.5)
  assert float(a_t[0, 0]) == pytest.approx(0.6 + 2.0 * float(td[0, 0]) * 0.1)
  # Landing step: absorbing, reward held: V_target = r / (1 - gamma).
  assert float(v_t[1, 0]) == pytest.approx(0.08 / 0.1)
  assert float(ac.noise_scale(ac.TrainConfig(), 0.0)) == pytest.approx(2.0)
  assert float(ac.noise_scale(ac.TrainConfig(), 1e6)) == pytest.approx(0.01, rel=1e-4)
  assert float(ac.noise_scale(ac.TrainConfig(), 5e5)) == pytest.approx(2 * math.sqrt(0.005), rel=1e-4)


SHORT_ITERS = 150


@pytest.fixture(scope="module")
def short_training():
  """Two learning seeds and one frozen control (lr = 0, same noise schedule) in one vmapped compiled call.

  The frozen run sees the same exploration noise decay, so any gain of the learners over it is learning, not
  just less noise.
  """
  env_cfg = CatchEnvConfig(control_period=20)
  cfg = ac.TrainConfig(env=env_cfg, num_envs=16, num_iterations=SHORT_ITERS,
                       noise_decay_steps=SHORT_ITERS * env_cfg.horizon * env_cfg.control_period)
  train = ac.make_train(cfg)
  hp = ac.HParams(lr=jnp.array([3e-3, 3e-3, 0.0]), alpha=10.0).broadcast(3)
  rngs = jax.vmap(jax.random.PRNGKey)(jnp.array([0, 1, 0]))
  state, metrics = jax.jit(jax.vmap(train))(rngs, hp)
  return jax.device_get((state, metrics))


def test_short_training_raises_value_and_reward(short_training):
  _, m = short_training
  first, last = slice(0, 20), slice(-30, None)
  frozen_value = m["value"][2, last].mean()
  frozen_reward = m["reward"][2, last].mean()
  # The frozen control really is frozen: its critic stays at the pessimistic initial value (~0.1).
  assert abs(frozen_value - m["value"][2, first].mean()) < 0.02
  value_gain = [m["value"][s, last].mean() - frozen_value for s in range(2)]
  reward_ratio = [m["reward"][s, last].mean() / frozen_reward for s in range(2)]
  # 150 updates of 16 trials: seeds learn at different speeds (measured: value +0.09 / +0.37 over the frozen
  # critic, reward x1.2 / x2.5 over the frozen actor), so each seed must clearly learn and the pair strongly.
  assert min(value_gain) > 0.05 and np.mean(value_gain) > 0.1, value_gain
  assert min(reward_ratio) > 1.1 and np.mean(reward_ratio) > 1.4, reward_ratio


def test_vmapped_seeds_differ(short_training):
  state, m = short_training
  k0 = np.asarray(state.params["params"]["input"]["kernel"])
  assert not np.allclose(k0[0], k0[1])
  assert not np.allclose(m["reward"][0], m["reward"][1])


def test_cli_smoke_train_and_evaluate(tmp_path):
  from experiments import catch

  with pytest.raises(ValueError, match="not a setting"):
    catch.parse_overrides(["learning_rate=0.1"])
  with pytest.raises(ValueError, match="unknown"):
    catch.make_settings("nope")
  out = tmp_path / "run"
  assert catch.main(["train", "--config", "smoke", "--out", str(out)]) == 0
  lines = (out / "metrics.jsonl").read_text().splitlines()
  assert len(lines) == catch.CONFIGS["smoke"]["num_iterations"]
  assert (out / "trajectories_none.png").stat().st_size > 1000
  res = tmp_path / "eval.json"
  assert catch.main(["evaluate", "--checkpoint", str(out), "--out", str(res), "--force", "constant"]) == 0
  payload = json.loads(res.read_text())
  for key in ("catch_rate", "mean_abs_error_m", "by_start", "force", "network", "device"):
    assert key in payload
  assert payload["force"] == "constant" and set(payload["by_start"]) == {"-4", "-2", "+0", "+2", "+4"}
  assert 0.0 <= payload["catch_rate"] <= 1.0
  assert catch.main(["evaluate", "--checkpoint", str(out), "--out", str(res), "--force", "random"]) == 0
  assert -5.0 < json.loads(res.read_text())["compensation_slope"] < 5.0
  assert catch.main(["evaluate", "--checkpoint", str(tmp_path / "missing"), "--out", str(res)]) == 2
  # Another config's run in the same folder is refused before training, naming a difference; the folder is kept.
  before = (out / "metrics.jsonl").read_text()
  assert catch.main(["train", "--config", "smoke", "--set", "hidden=7", "--out", str(out)]) == 2
  assert (out / "metrics.jsonl").read_text() == before
  with pytest.raises(ValueError, match=r"holds a catch run of other settings, which differ at hidden \(stored"):
    catch._check_out_folder(str(out), catch.make_settings("smoke", {"hidden": 7}))
  catch._check_out_folder(str(out), catch.make_settings("smoke"))  # the same settings may train again
  with pytest.raises(ValueError, match="values must be numbers"):
    catch._parse_grid(["lr=abc"])


def test_compensation_slope():
  from experiments.catch import compensation_slope

  external = np.array([-0.4, -0.1, 0.2, 0.5])
  active = np.ones((6, 4), bool)
  active[4:, 0] = False  # after landing: not counted
  cancel = np.broadcast_to(-external, (6, 4)).copy()
  cancel[4:, 0] = 9.0
  assert compensation_slope(external, cancel, active) == pytest.approx(-1.0)
  assert compensation_slope(external, np.full((6, 4), 0.3), active) == pytest.approx(0.0)
  assert compensation_slope(external, cancel * 0.5 + 0.2, active) == pytest.approx(-0.5)


def test_viscous_resistance_sets_a_terminal_speed():
  env = CatchEnv(CatchEnvConfig(control_period=1, resistance="viscous"))
  r, m, b = env.cfg.wheel_radius, env.cfg.robot_mass, env.cfg.resistance_torque

  @functools.partial(jax.jit, static_argnums=0)
  def drive(seconds):
    s = env.reset_to(0.0, 12.0, 0.0)
    s, _ = jax.lax.scan(lambda s, _: (env.step(s, 1.0), None), s, None, length=int(seconds / env.cfg.timestep))
    return s.data.qvel[env.ROBOT]

  # m dv/dt = tau / r - (b / r^2) v: v(t) = (tau r / b) (1 - exp(-t / (m r^2 / b))); 1 Nm -> 4 m/s, 0.8 s.
  v_inf, tc = 1.0 * r / b, m * r * r / b
  for t in (0.8, 4.0):
    assert float(drive(t)) == pytest.approx(v_inf * (1 - math.exp(-t / tc)), rel=0.02)
  with pytest.raises(ValueError, match="resistance"):
    CatchEnvConfig(resistance="stiction")


def test_critic_warmup_and_reward_width_schedule():
  """Beyond the paper: during ``critic_warmup`` only the critic learns; ``sigma_end_ratio`` narrows the reward."""
  net, params, traj = _tiny_problem()
  loss = lambda p, w: ac.actor_critic_loss(net, p, traj, 0.9, 3.0, actor_weight=w)[0]
  g_full, g_critic = jax.grad(loss)(params, 1.0), jax.grad(loss)(params, 0.0)
  # The shared output layer's columns are (critic, actor): with the actor's term off its column gets no gradient.
  out_full, out_critic = (np.asarray(g["params"]["output"]["kernel"]) for g in (g_full, g_critic))
  assert np.abs(out_full[:, 1]).max() > 0 and np.abs(out_critic[:, 1]).max() == 0
  np.testing.assert_allclose(out_critic[:, 0], out_full[:, 0], rtol=1e-6)
  hp = ac.HParams(sigma=2.0, sigma_end_ratio=0.25)
  assert float(hp.env_params(0.0).sigma) == pytest.approx(2.0)
  assert float(hp.env_params(0.5).sigma) == pytest.approx(1.0)
  assert float(hp.env_params(1.0).sigma) == pytest.approx(0.5)
  assert float(ac.HParams().env_params(0.7).sigma) == pytest.approx(2.0)  # the paper's: constant
  # In the trainer, two runs vmapped: a warm-up longer than the run (4 of 4 updates) and one that ends (2 of 4).
  # The logged reward width follows its schedule; the noise schedule waits for the warm-up's end; during the
  # warm-up the actor's output weights stay put while the critic's move, and after it the actor's move too.
  cfg = ac.TrainConfig(env=CatchEnvConfig(control_period=20), num_envs=2, num_iterations=4, hidden=4)
  train = ac.make_train(cfg)
  hp = ac.HParams(sigma_end_ratio=0.25, critic_warmup=jnp.array([4.0, 2.0])).broadcast(2)
  state, m = jax.jit(jax.vmap(train))(jnp.stack([jax.random.PRNGKey(0)] * 2), hp)
  np.testing.assert_allclose(np.asarray(m["sigma"][0]), 2.0 * 0.25 ** (np.arange(4) / 4), rtol=1e-5)
  np.testing.assert_array_equal(np.asarray(m["actor_weight"]), [[0, 0, 0, 0], [0, 0, 1, 1]])
  steps = cfg.sim_steps_per_iteration
  expected_noise = [float(ac.noise_scale(cfg, max(i - 2, 0) * steps)) for i in range(4)]
  np.testing.assert_allclose(np.asarray(m["noise"][1]), expected_noise, rtol=1e-6)
  np.testing.assert_allclose(np.asarray(m["noise"][0]), 2.0, rtol=1e-6)
  init = jax.jit(train.init)(jax.random.PRNGKey(0), ac.HParams())
  moved = np.abs(np.asarray(state.params["params"]["output"]["kernel"])
                 - np.asarray(init.params["params"]["output"]["kernel"])[None])
  assert moved[0, :, 0].max() > 0 and moved[0, :, 1].max() == 0  # warm-up: the critic's column moved, not the actor's
  assert moved[1, :, 1].max() > 0  # after the warm-up the actor learns
  # Values that would silently ruin a run fail before any compile, naming the setting.
  from experiments.catch import CatchSettings, _parse_grid
  with pytest.raises(ValueError, match="sigma_end_ratio=0.0 must be > 0"):
    CatchSettings(sigma_end_ratio=0.0)
  with pytest.raises(ValueError, match="actor would never learn"):
    CatchSettings(critic_warmup=4920.0)
  with pytest.raises(ValueError, match="critic_warmup=-1.0 must be >= 0"):
    _parse_grid(["critic_warmup=-1"])


def test_lambda_credit_spreads_td_errors_to_the_landing():
  """Beyond the paper: ``actor_lambda`` / ``critic_lambda`` replace r_hat_t by sum_k (gamma lambda)^k r_hat_t+k,
  stopping at the landing step; lambda = 0 is the paper's one-step rule exactly."""
  rng = np.random.default_rng(0)
  T, gamma = 6, 0.9
  values = jnp.asarray(rng.uniform(0, 1, (T + 1, 2)), jnp.float32)
  actors = jnp.asarray(rng.uniform(0, 1, (T + 1, 2)), jnp.float32)
  reward = jnp.asarray(rng.uniform(0, 0.09, (T, 2)), jnp.float32)
  rnd = jnp.asarray(rng.uniform(-0.5, 0.5, (T, 2)), jnp.float32)
  lands = jnp.zeros((T, 2), bool).at[3, 0].set(True).at[5, 1].set(True)
  v0, a0, td = ac.td_targets(values, actors, reward, rnd, lands, gamma, 2.0)
  v1, a1, td1 = ac.td_targets(values, actors, reward, rnd, lands, gamma, 2.0, actor_lambda=0.0, critic_lambda=0.0)
  np.testing.assert_array_equal(np.asarray(v0), np.asarray(v1))
  np.testing.assert_array_equal(np.asarray(a0), np.asarray(a1))
  lam = 0.7
  vl, al, tdl = ac.td_targets(values, actors, reward, rnd, lands, gamma, 2.0, actor_lambda=1.0, critic_lambda=lam)
  np.testing.assert_array_equal(np.asarray(tdl), np.asarray(td))  # the logged TD error stays one-step
  td = np.asarray(td)
  for b, land in ((0, 3), (1, 5)):
    for t in range(land + 1):
      mc = sum(gamma ** (k - t) * td[k, b] for k in range(t, land + 1))
      # lambda = 1 telescopes to the discounted return to the landing (absorbing value included) minus V.
      ret = sum(gamma ** (k - t) * float(reward[k, b]) for k in range(t, land + 1))
      ret += gamma ** (land - t + 1) * float(reward[land, b]) / (1 - gamma)
      assert float(al[t, b]) == pytest.approx(float(actors[t, b]) + 2.0 * mc * float(rnd[t, b]), abs=1e-5)
      assert mc == pytest.approx(ret - float(values[t, b]), abs=1e-5)
      gae = sum((gamma * lam) ** (k - t) * td[k, b] for k in range(t, land + 1))
      assert float(vl[t, b]) == pytest.approx(float(values[t, b]) + gae, abs=1e-5)
  from experiments.catch import CatchSettings, _parse_grid
  with pytest.raises(ValueError, match="actor_lambda=1.5 must be in"):
    CatchSettings(actor_lambda=1.5)
  with pytest.raises(ValueError, match="critic_lambda=-0.1 must be in"):
    _parse_grid(["critic_lambda=-0.1"])


def test_catch_benchmark_times_the_named_config(tmp_path):
  from experiments import bench

  out = tmp_path / "bench.json"
  assert bench.main(["--suite", "catch", "--config", "smoke", "--envs", "3", "--iterations", "2", "--repeats", "1",
                     "--json", str(out)]) == 0
  result = json.loads(out.read_text())
  assert result["config"] == "smoke" and result["envs"] == 3 and result["control_period"] == 20
  assert result["config_schedule_updates"] == 6  # the smoke config's own length, not the timed --iterations
  assert result["control_steps_per_s"] > 0 and np.isfinite(result["final_reward_mean"])
