"""The decisive check: one MuJoCo step of the MJCF equals one RK4 step of the analytic model.

A model that does not match the simulator voids every guarantee of the safety filter.
"""

import math
import time

import mujoco
import numpy as np
import pytest
import torch

from deepra.config import problem_config
from deepra.envs.model import CartPoleParams
from deepra.problem import problem_from_config

N_STATES = 12_000  # before discarding states whose step would touch the slider limit
TOL = 1e-6


@pytest.fixture(scope="module")
def params() -> CartPoleParams:
    # Built from the very CartPole object the problem config makes: one source of truth.
    problem = problem_from_config(problem_config("cartpole"))
    return CartPoleParams.from_dynamics(problem.dynamics)


def rk4_step(params: CartPoleParams, z: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """The library's RK4 step of ``f(z, u, d=0)`` (control held), what the certification
    rollouts and the backup loss integrate with."""
    return params.dynamics().rk4_step(z, u, None, params.timestep)


def mujoco_step(model: mujoco.MjModel, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    out = np.empty_like(z)
    for i in range(len(z)):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = z[i, :2]
        data.qvel[:] = z[i, 2:]
        data.ctrl[0] = u[i]
        mujoco.mj_step(model, data)
        out[i, :2], out[i, 2:] = data.qpos, data.qvel
    return out


def wrap(th: np.ndarray) -> np.ndarray:
    return np.remainder(th + math.pi, 2 * math.pi) - math.pi


def test_one_step_matches_rk4_model(params: CartPoleParams) -> None:
    rng = np.random.default_rng(0)
    r = params.slider_range
    # Grid bounds (x +-1.9, theta any, velocities +-10), x kept inside the rail.
    z = np.column_stack(
        [
            rng.uniform(-r, r, N_STATES),
            rng.uniform(-math.pi, math.pi, N_STATES),
            rng.uniform(-10, 10, N_STATES),
            rng.uniform(-10, 10, N_STATES),
        ]
    )
    u = rng.uniform(-1, 1, N_STATES)
    # The slider limit is a constraint the analytic model does not have: drop states whose
    # step could reach it (|xdd| < 25 m/s^2 here, so the cart moves < 0.01 |xdot| + 0.002).
    keep = np.abs(z[:, 0]) + 0.01 * np.abs(z[:, 2]) + 0.002 < r
    z, u = z[keep], u[keep]
    assert len(z) >= 10_000, len(z)

    t0 = time.perf_counter()
    sim = mujoco_step(params.build(), z, u)
    t_sim = time.perf_counter() - t0
    ref = rk4_step(
        params, torch.as_tensor(z, dtype=torch.float64), torch.as_tensor(u[:, None])
    ).numpy()

    err = np.abs(sim - ref)
    err[:, 1] = np.abs(wrap(sim[:, 1] - ref[:, 1]))
    worst = err.max(axis=0)
    print(
        f"\nmodel vs MuJoCo over {len(z)} states: max abs error per component "
        f"[x, theta, xdot, thetadot] = {worst.tolist()} (MuJoCo loop {t_sim:.2f} s)"
    )
    assert np.all(worst <= TOL), worst
    # theta: same sign convention (no mirror) and the same point on the circle after wrapping.
    ws, wr = wrap(sim[:, 1]), wrap(ref[:, 1])
    off_cut = np.abs(np.abs(wr) - math.pi) > 1e-6  # away from the +-pi branch cut
    assert np.array_equal(np.sign(ws[off_cut]), np.sign(wr[off_cut]))
    assert np.all(np.abs(ws[off_cut] - wr[off_cut]) <= TOL)


def test_theta_sign_convention(params: CartPoleParams) -> None:
    """theta > 0 about +y puts the tip at (x + l sin th, l cos th) relative to the cart."""
    model = params.build()
    data = mujoco.MjData(model)
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    cart = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cart")
    for x, th in [(0.3, 0.4), (-1.0, -2.5), (0.0, math.pi / 2), (0.5, 3.0)]:
        data.qpos[:] = x, th
        mujoco.mj_forward(model, data)
        rel = data.site_xpos[tip] - data.xpos[cart]
        l = params.pole_length
        np.testing.assert_allclose(rel, [l * math.sin(th), 0.0, l * math.cos(th)], atol=1e-12)
        np.testing.assert_allclose(data.xpos[cart][0], x, atol=1e-12)


def test_gravity_pulls_a_tilted_pole_further(params: CartPoleParams) -> None:
    """Released at theta > 0 with no force, theta grows in both the simulator and the model."""
    model = params.build()
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0, 0.1
    for _ in range(10):
        mujoco.mj_step(model, data)
    z = rk4_step(
        params,
        torch.tensor([[0.0, 0.1, 0.0, 0.0]], dtype=torch.float64),
        torch.zeros(1, 1, dtype=torch.float64),
    )
    assert data.qpos[1] > 0.1 and data.qvel[1] > 0 and z[0, 3] > 0
    assert data.qvel[0] < 0  # the cart recoils away from the falling tip


def test_mjcf_uses_the_params() -> None:
    p = CartPoleParams(
        cart_mass=2.0,
        pole_mass=0.3,
        pole_length=0.7,
        gravity=9.0,
        gear=5.0,
        timestep=0.005,
        slider_range=1.2,
    )
    m = p.build()
    assert m.opt.timestep == 0.005 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.0])
    np.testing.assert_allclose(m.body_mass[1:], [2.0, 0.3])
    np.testing.assert_allclose(m.body_ipos[2], [0, 0, 0.7])
    np.testing.assert_allclose(m.jnt_range[0], [-1.2, 1.2])
    np.testing.assert_allclose(m.actuator_gear[0, 0], 5.0)
    np.testing.assert_allclose(m.actuator_ctrlrange[0], [-1, 1])
    np.testing.assert_allclose(m.dof_damping, 0.0)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    d = p.dynamics()
    assert (d.M, d.m, d.l, d.g, d.gear) == (2.0, 0.3, 0.7, 9.0, 5.0)


def test_params_reject_nonsense() -> None:
    with pytest.raises(ValueError, match="pole_mass"):
        CartPoleParams(pole_mass=0.0)
    with pytest.raises(ValueError, match="CartPole"):
        CartPoleParams.from_dynamics(object())  # type: ignore[arg-type]
