"""The gymnax 1.0 environment against the real gymnax: registration, the same episodes as the native
env, gymnax's own wrappers under vmap and scan, and jaxnav without gymnax."""
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gymnax = pytest.importorskip("gymnax")
from gymnax.environments import environment, spaces  # noqa: E402
from gymnax.wrappers import FlattenObservationWrapper, LogWrapper  # noqa: E402

import jaxnav  # noqa: E402
from jaxnav.env.gymnax_env import GymnaxNavEnv  # noqa: E402

B, T = 8, 80  # environments, steps


def test_every_scenario_of_every_world_is_registered():
    for version in jaxnav.VERSIONS:
        for name in jaxnav.scenario_names(version):
            assert f"JaxNav-{name}" in gymnax.registered_envs
    env, params = gymnax.make("JaxNav-static3-v0", sensor_noise=0.0)
    assert isinstance(env, environment.Environment) and env.name == "JaxNav-static3-v0"
    assert env.nav.world == "v0" and params == jaxnav.make("static3-v0", sensor_noise=0.0)[1]
    assert isinstance(env.action_space(params), spaces.Box) and env.action_space(params).shape == (2,)
    assert isinstance(env.observation_space(params), spaces.Box) and env.observation_space(params).shape == (23,)
    assert isinstance(env.state_space(params), spaces.Dict)
    assert env == GymnaxNavEnv("static3-v0", sensor_noise=0.0)
    assert hash(env) == hash(GymnaxNavEnv("static3-v0", sensor_noise=0.0))


@pytest.mark.slow
def test_gymnax_make_steps_as_the_native_env_on_the_same_keys_and_logs_through_gymnax_wrappers():
    """gymnax.make's env, inside gymnax's own LogWrapper(FlattenObservationWrapper(.)), under
    vmap and scan, against the native env on the same keys; returns logged across auto-resets."""
    genv, gparams = gymnax.make("JaxNav-training-v1")
    env, params = jaxnav.make("training-v1")
    assert gparams == params
    wrapped = LogWrapper(FlattenObservationWrapper(genv))
    keys = jax.random.split(jax.random.PRNGKey(0), B)

    def run(reset, step, extra):
        obs, st = jax.vmap(reset, in_axes=(0, None))(keys, params)

        def body(st, k):
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (B, 2), minval=-1.0, maxval=1.0)
            out = jax.vmap(step, in_axes=(0, 0, 0, None))(jax.random.split(ks, B), st, a, params)
            return out[1], out + extra(out[1])

        return obs, st, jax.lax.scan(body, st, jax.random.split(jax.random.PRNGKey(1), T))[1]

    def methods(st):  # gymnax's optional methods on the stepped (auto-reset) states
        st = st.env_state
        return (jax.vmap(genv.is_terminated, in_axes=(0, None))(st, params),
                jax.vmap(genv.discount, in_axes=(0, None))(st, params),
                jax.vmap(genv.state_space(params).contains)(st),
                jax.vmap(lambda k, s: genv.observe(k, s, None, params))(keys, st))  # gymnax 1.0's keyed hook

    g_obs, g_st, (obs, st, rew, term, trunc, info, *g_meth) = jax.device_get(
        jax.jit(lambda: run(wrapped.reset, wrapped.step, methods))())
    n_obs, n_st, (nobs, nst, nrew, done, ninfo, n_observe) = jax.device_get(jax.jit(lambda: run(
        env.reset, env.step, lambda s: (jax.vmap(lambda k, s: env.get_obs(k, s, params))(keys, s),)))())
    assert done.sum() >= 2 * B  # auto-resets happened
    # The same programs, compiled apart (gymnax jits its step): equal to float rounding, flags exactly.
    for got, want in [(g_obs, n_obs), (g_st.env_state, n_st), (obs, nobs), (st.env_state, nst), (rew, nrew),
                      (info["final_observation"], ninfo["final_observation"]), (g_meth[3], n_observe)]:
        jax.tree.map(lambda g, w: np.testing.assert_allclose(g, w, rtol=1e-5, atol=1e-5), got, want)
    np.testing.assert_array_equal(st.env_state.num_vertices, nst.num_vertices)
    np.testing.assert_array_equal(st.env_state.time, nst.time)
    np.testing.assert_array_equal(term, ninfo["terminated"])
    np.testing.assert_array_equal(term | trunc, done)
    # gymnax's truncation is the time limit; the native flag leaves out a terminal last step.
    np.testing.assert_array_equal(trunc & ~term, ninfo["truncated"])
    np.testing.assert_array_equal(info["discount"], ninfo["discount"])
    # step auto-resets, so no state it returns is terminal: fresh after an ending, going on otherwise.
    terminated, discount, inside, _ = g_meth
    assert not terminated.any() and np.all(discount == 1.0) and inside.all()
    # LogWrapper: at each episode end, the return and length of the episode that just ended.
    np.testing.assert_array_equal(info["returned_episode"], done)
    for b in range(B):
        acc, n = 0.0, 0
        for t in range(T):
            acc, n = acc + rew[t, b], n + 1
            if done[t, b]:
                np.testing.assert_allclose(info["returned_episode_returns"][t, b], acc, rtol=1e-5, atol=1e-3)
                assert info["returned_episode_lengths"][t, b] == n
                acc, n = 0.0, 0
    np.testing.assert_array_equal(info["returned_episode_valid"][-1], done.any(0))


def _python(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@pytest.mark.slow
def test_import_jaxnav_leaves_gymnax_alone_and_the_gymnax_module_registers():
    assert _python("import sys, jaxnav\n"
                   "assert 'gymnax' not in sys.modules  # nor JAX's backend started by it\n"
                   "import gymnax\n"
                   "assert not any(i.startswith('JaxNav-') for i in gymnax.registered_envs)  # no import hook\n"
                   "import jaxnav.env.gymnax_env\n"
                   "env, params = gymnax.make('JaxNav-training-v1')\n"
                   "print(env.name, params.max_steps_in_episode)") == "JaxNav-training-v1 300"


def test_importing_the_gymnax_module_first_registers_without_a_warning():
    assert _python("import warnings; warnings.simplefilter('error')\n"
                   "import jaxnav.env.gymnax_env, gymnax\n"
                   "print(gymnax.make('JaxNav-static3-v1')[0].name)") == "JaxNav-static3-v1"


def test_jaxnav_imports_and_runs_without_gymnax():
    assert _python("import sys; sys.modules['gymnax'] = None\n"  # `import gymnax` now raises ImportError
                   "import jaxnav\n"
                   "env, params = jaxnav.make('training-v1')\n"
                   "print(env.observation_space(params).shape, params.max_steps_in_episode)") == "(23,) 300"


@pytest.mark.slow
def test_step_equals_gymnax_base_step_which_resets_every_environment():
    genv, params = gymnax.make("JaxNav-dynamic-v1", max_steps_in_episode=4)
    n = 24
    obs, st = jax.vmap(genv.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(3), n), params)
    keys = jax.random.split(jax.random.PRNGKey(4), n)
    a = jax.random.uniform(jax.random.PRNGKey(5), (n, 2), minval=-1.0, maxval=1.0)
    st = st.replace(time=st.time + jnp.arange(n) % 4)  # a quarter of them at the time limit
    base = lambda k, s, act, p: environment.Environment.step.__wrapped__(genv, k, s, act, p)
    want = jax.jit(jax.vmap(base, in_axes=(0, 0, 0, None)))(keys, st, a, params)
    got = jax.jit(jax.vmap(genv.step, in_axes=(0, 0, 0, None)))(keys, st, a, params)
    assert jax.tree.structure(got) == jax.tree.structure(want) and int((want[3] | want[4]).sum()) >= n // 4
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):  # resets over fewer rows: float rounding
        if jnp.issubdtype(w.dtype, jnp.floating):
            np.testing.assert_allclose(g, w, atol=2e-5)
        else:
            np.testing.assert_array_equal(g, w)
