"""Dynamics: closed-form cartpole, and the Hamiltonian machinery against brute force.

The truth here never comes from deepra's own derived quantities: the cartpole equations are
written out again from docs/reference.md (and checked against energy conservation), and the
Hamiltonian, optimal inputs and dissipation bounds are brute-forced over every vertex of the
control and disturbance boxes (a function affine in the inputs attains its extremes there).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from deepra.dynamics import CartPole, ControlAffineDynamics, DoubleIntegrator

AUTHORS_DBAR = (0.02, 0.02, 0.05, 0.05)
DTYPES = [torch.float32, torch.float64]


# --- independent truth ---------------------------------------------------------------------
def cartpole_f_reference(x, u, d, M=1.0, m=0.1, l=1.0, g=9.81, gear=10.0):
    """docs/reference.md's equations of motion, in numpy float64, plus additive disturbance."""
    x = np.asarray(x, dtype=np.float64)
    th, xd, thd = x[..., 1], x[..., 2], x[..., 3]
    F = gear * np.asarray(u, dtype=np.float64)[..., 0]
    s, c = np.sin(th), np.cos(th)
    den = M + m * s**2
    xdd = (F + m * s * (l * thd**2 - g * c)) / den
    thdd = ((M + m) * g * s - F * c - m * l * thd**2 * s * c) / (l * den)
    return np.stack([xd, thd, xdd, thdd], -1) + np.asarray(d, dtype=np.float64)


def double_integrator_f_reference(x, u, d):
    x = np.asarray(x, dtype=np.float64)
    return np.stack([x[..., 1], np.asarray(u)[..., 0] + np.asarray(d)[..., 0]], -1)


def vertices(lo, hi):
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    return np.array(
        [
            np.where(np.array(bits, dtype=bool), hi, lo)
            for bits in itertools.product((0, 1), repeat=lo.size)
        ]
    )


def brute_force(f_ref, x, p, u_lo, u_hi, d_lo, d_hi):
    """max_u min_d p.f over the vertices; the maximising u and minimising d; per-state max |f_i|."""
    U, D = vertices(u_lo, u_hi), vertices(d_lo, d_hi)
    batch = x.shape[:-1]
    # values[..., a, b] = p . f(x, U[a], D[b])
    F = np.stack(
        [
            np.stack(
                [
                    f_ref(
                        x,
                        np.broadcast_to(uu, (*batch, uu.size)),
                        np.broadcast_to(dd, (*batch, dd.size)),
                    )
                    for dd in D
                ],
                -2,
            )
            for uu in U
        ],
        -3,
    )  # (..., |U|, |D|, n)
    vals = (F * p[..., None, None, :]).sum(-1)
    inner = vals.min(-1)  # min over d for each u
    H = inner.max(-1)
    a_star = inner.argmax(-1)
    u_star = U[a_star]
    d_star = D[vals[..., 0, :].argmin(-1)]  # d does not couple with u: any row gives the argmin
    bound = np.abs(F).max(axis=(-3, -2))
    return H, u_star, d_star, bound


# --- a generic affine system to exercise the base class (asymmetric boxes, m = k = 2) -------
class RandomAffine(ControlAffineDynamics):
    state_names = ("a", "b", "c")

    def __init__(self, seed=0):
        rng = np.random.default_rng(seed)
        self.A = rng.standard_normal((3, 3))
        self.B = rng.standard_normal((3, 2))
        self.C = rng.standard_normal((3, 2))
        super().__init__([-0.5, 0.2], [2.0, 1.0], [-0.3, -1.0], [0.1, 0.4])

    def f0(self, x):
        A = torch.as_tensor(self.A, dtype=x.dtype)
        return torch.sin(x) @ A.T + x[..., :1] ** 2

    def G(self, x):
        B = torch.as_tensor(self.B, dtype=x.dtype)
        return B * (1 + x[..., 0, None, None] ** 2)

    def D(self, x):
        C = torch.as_tensor(self.C, dtype=x.dtype)
        return C * torch.cos(x[..., 1, None, None])


def random_affine_f_reference(dyn):
    def f(x, u, d):
        x = np.asarray(x, dtype=np.float64)
        f0 = np.sin(x) @ dyn.A.T + x[..., :1] ** 2
        G = dyn.B * (1 + x[..., 0, None, None] ** 2)
        D = dyn.C * np.cos(x[..., 1, None, None])
        return f0 + (G @ np.asarray(u)[..., None])[..., 0] + (D @ np.asarray(d)[..., None])[..., 0]

    return f


def cartpole_states(rng, shape):
    lo = np.array([-2.0, -np.pi, -10.0, -10.0])
    return rng.uniform(lo, -lo, size=(*shape, 4))


CASES = {
    "cartpole": (
        lambda: CartPole(disturbance=AUTHORS_DBAR),
        cartpole_f_reference,
        cartpole_states,
        ([-1.0], [1.0], [-v for v in AUTHORS_DBAR], list(AUTHORS_DBAR)),
    ),
    "cartpole_asym": (
        lambda: CartPole(control_lo=(-0.3,), control_hi=(1.0,), disturbance=AUTHORS_DBAR),
        cartpole_f_reference,
        cartpole_states,
        ([-0.3], [1.0], [-v for v in AUTHORS_DBAR], list(AUTHORS_DBAR)),
    ),
    "double_integrator": (
        lambda: DoubleIntegrator(u_max=1.5, disturbance=0.4),
        double_integrator_f_reference,
        lambda rng, shape: rng.uniform(-3, 3, size=(*shape, 2)),
        ([-1.5], [1.5], [-0.4], [0.4]),
    ),
}


@pytest.mark.parametrize("dtype", DTYPES, ids=str)
@pytest.mark.parametrize("case", list(CASES))
def test_hamiltonian_and_optimal_inputs_match_vertex_brute_force(case, dtype):
    make, f_ref, sample, boxes = CASES[case]
    dyn = make()
    rng = np.random.default_rng(1)
    x = sample(rng, (200,))
    p = rng.standard_normal(x.shape) * rng.choice([0.1, 1.0, 10.0], size=x.shape)
    H, u_star, d_star, _ = brute_force(f_ref, x, p, *boxes)

    xt, pt = torch.tensor(x, dtype=dtype), torch.tensor(p, dtype=dtype)
    got = dyn.hamiltonian(xt, pt)
    assert got.dtype == dtype and got.shape == (200,)
    tol = 1e-10 if dtype == torch.float64 else 2e-4
    np.testing.assert_allclose(got.double().numpy(), H, rtol=tol, atol=tol * 10)
    np.testing.assert_allclose(dyn.optimal_control(xt, pt).double().numpy(), u_star, atol=1e-6)
    np.testing.assert_allclose(dyn.optimal_disturbance(xt, pt).double().numpy(), d_star, atol=1e-6)


@pytest.mark.parametrize("dtype", DTYPES, ids=str)
def test_base_class_with_two_inputs_and_asymmetric_boxes(dtype):
    dyn = RandomAffine()
    rng = np.random.default_rng(2)
    x = rng.uniform(-2, 2, size=(300, 3))
    p = rng.standard_normal((300, 3))
    f_ref = random_affine_f_reference(dyn)
    boxes = (dyn.u_lo.numpy(), dyn.u_hi.numpy(), dyn.d_lo.numpy(), dyn.d_hi.numpy())
    H, u_star, d_star, bound = brute_force(f_ref, x, p, *boxes)
    xt, pt = torch.tensor(x, dtype=dtype), torch.tensor(p, dtype=dtype)
    tol = 1e-10 if dtype == torch.float64 else 2e-4
    np.testing.assert_allclose(dyn.hamiltonian(xt, pt).double().numpy(), H, rtol=tol, atol=tol * 10)
    np.testing.assert_allclose(dyn.optimal_control(xt, pt).double().numpy(), u_star, atol=1e-6)
    np.testing.assert_allclose(dyn.optimal_disturbance(xt, pt).double().numpy(), d_star, atol=1e-6)
    np.testing.assert_allclose(
        dyn.dissipation_bound(xt).double().numpy(), bound, rtol=tol, atol=tol
    )
    # the optimal inputs attain the Hamiltonian through the full vector field
    fu = dyn.f(xt, dyn.optimal_control(xt, pt), dyn.optimal_disturbance(xt, pt))
    np.testing.assert_allclose((fu * pt).sum(-1).double().numpy(), H, rtol=tol, atol=tol * 10)


@pytest.mark.parametrize("dtype", DTYPES, ids=str)
@pytest.mark.parametrize("case", list(CASES))
def test_dissipation_bound_is_the_vertex_max_and_bounds_every_input(case, dtype):
    make, f_ref, sample, boxes = CASES[case]
    dyn = make()
    rng = np.random.default_rng(3)
    x = sample(rng, (100,))
    _, _, _, bound = brute_force(f_ref, x, np.zeros_like(x), *boxes)
    got = dyn.dissipation_bound(torch.tensor(x, dtype=dtype))
    assert got.dtype == dtype and got.shape == x.shape
    tol = 1e-10 if dtype == torch.float64 else 1e-5
    np.testing.assert_allclose(got.double().numpy(), bound, rtol=tol, atol=tol)
    # random inputs inside the boxes never exceed it
    u_lo, u_hi, d_lo, d_hi = (np.asarray(b, dtype=np.float64) for b in boxes)
    for _ in range(20):
        u = rng.uniform(u_lo, u_hi, size=(100, u_lo.size))
        d = rng.uniform(d_lo, d_hi, size=(100, d_lo.size))
        assert (np.abs(f_ref(x, u, d)) <= bound * (1 + 1e-12) + 1e-12).all()


def test_cartpole_vector_field_matches_reference_equations():
    dyn = CartPole(disturbance=AUTHORS_DBAR)
    rng = np.random.default_rng(4)
    x = cartpole_states(rng, (500,))
    x[:, 1] = rng.uniform(-3 * np.pi, 3 * np.pi, 500)  # unwrapped angles too
    u = rng.uniform(-1, 1, (500, 1))
    d = rng.uniform(-1, 1, (500, 4)) * np.array(AUTHORS_DBAR)
    got = dyn.f(torch.tensor(x), torch.tensor(u), torch.tensor(d)).numpy()
    np.testing.assert_allclose(got, cartpole_f_reference(x, u, d), rtol=1e-12, atol=1e-12)
    # without a disturbance argument, d = 0
    got0 = dyn.f(torch.tensor(x), torch.tensor(u)).numpy()
    np.testing.assert_allclose(got0, cartpole_f_reference(x, u, 0.0), rtol=1e-12, atol=1e-12)


def test_cartpole_other_parameters_match_reference_equations():
    params = dict(cart_mass=2.0, pole_mass=0.3, pole_length=0.7, gravity=9.8, gear=5.0)
    dyn = CartPole(**params, disturbance=(0, 0, 0, 0))
    rng = np.random.default_rng(5)
    x, u = cartpole_states(rng, (100,)), rng.uniform(-1, 1, (100, 1))
    ref = cartpole_f_reference(x, u, 0.0, M=2.0, m=0.3, l=0.7, g=9.8, gear=5.0)
    np.testing.assert_allclose(
        dyn.f(torch.tensor(x), torch.tensor(u)).numpy(), ref, rtol=1e-12, atol=1e-12
    )


def test_cartpole_energy_balance():
    """Physics check independent of any written-out equations: dE/dt = F xdot (no damping).

    Tip at (x + l sin th, l cos th): E = (M+m) xd^2/2 + m l cos(th) xd thd + m l^2 thd^2/2
    + m g l cos(th).
    """
    M, m, l, g, gear = 1.0, 0.1, 1.0, 9.81, 10.0
    dyn = CartPole(disturbance=(0, 0, 0, 0))
    rng = np.random.default_rng(6)
    x = torch.tensor(cartpole_states(rng, (200,)), requires_grad=True)
    u = torch.tensor(rng.uniform(-1, 1, (200, 1)))
    th, xd, thd = x[:, 1], x[:, 2], x[:, 3]
    E = (
        (M + m) * xd**2 / 2
        + m * l * torch.cos(th) * xd * thd
        + m * l**2 * thd**2 / 2
        + m * g * l * torch.cos(th)
    )
    (dE,) = torch.autograd.grad(E.sum(), x)
    power = (dE * dyn.f(x.detach(), u)).sum(-1)
    np.testing.assert_allclose(
        power.numpy(), (gear * u[:, 0] * x[:, 2]).detach().numpy(), rtol=1e-9, atol=1e-9
    )


def test_batching_over_several_leading_dims():
    dyn = CartPole(disturbance=AUTHORS_DBAR)
    rng = np.random.default_rng(7)
    x = torch.tensor(cartpole_states(rng, (3, 4, 5)))
    p = torch.tensor(rng.standard_normal((3, 4, 5, 4)))
    u = torch.tensor(rng.uniform(-1, 1, (3, 4, 5, 1)))
    flat = lambda t: t.reshape(-1, t.shape[-1])  # noqa: E731
    for name, out, ref in [
        ("hamiltonian", dyn.hamiltonian(x, p), dyn.hamiltonian(flat(x), flat(p))),
        ("optimal_control", dyn.optimal_control(x, p), dyn.optimal_control(flat(x), flat(p))),
        (
            "optimal_disturbance",
            dyn.optimal_disturbance(x, p),
            dyn.optimal_disturbance(flat(x), flat(p)),
        ),
        ("dissipation_bound", dyn.dissipation_bound(x), dyn.dissipation_bound(flat(x))),
        ("f", dyn.f(x, u), dyn.f(flat(x), flat(u))),
    ]:
        assert out.shape[:3] == (3, 4, 5), name
        torch.testing.assert_close(out.reshape(ref.shape), ref, msg=name)
    # and the flattened results are themselves right (one spot-check against the reference)
    H, *_ = brute_force(
        cartpole_f_reference,
        flat(x).numpy(),
        flat(p).numpy(),
        [-1],
        [1],
        [-v for v in AUTHORS_DBAR],
        AUTHORS_DBAR,
    )
    np.testing.assert_allclose(dyn.hamiltonian(x, p).reshape(-1).numpy(), H, rtol=1e-10)
    # a single unbatched state works too
    assert dyn.hamiltonian(x[0, 0, 0], p[0, 0, 0]).shape == ()


def test_optimal_control_at_zero_switch_is_box_centre():
    dyn = CartPole(control_lo=(-0.2,), control_hi=(1.0,))
    x = torch.tensor([[0.0, 0.3, 0.0, 0.0]], dtype=torch.float64)
    p = torch.tensor([[1.0, 1.0, 0.0, 0.0]], dtype=torch.float64)  # p . G = 0
    assert torch.allclose(dyn.optimal_control(x, p), torch.tensor([[0.4]], dtype=torch.float64))


def test_wrap_periodic_coordinates():
    dyn = CartPole()
    x = torch.tensor(
        [[5.0, 3 * math.pi / 2, 1.0, 2.0], [0.0, -math.pi, 0.0, 0.0], [0.0, 7.0, 0.0, 0.0]],
        dtype=torch.float64,
    )
    w = dyn.wrap(x)
    assert torch.equal(w[:, [0, 2, 3]], x[:, [0, 2, 3]])
    np.testing.assert_allclose(
        w[:, 1].numpy(), [-math.pi / 2, -math.pi, 7.0 - 2 * math.pi], atol=1e-12
    )
    assert (w[:, 1] >= -math.pi).all() and (w[:, 1] < math.pi).all()
    assert torch.equal(
        x[0, 1], torch.tensor(3 * math.pi / 2, dtype=torch.float64)
    )  # input untouched


@pytest.mark.parametrize(
    "method", ["hamiltonian", "optimal_control", "optimal_disturbance", "dissipation_bound", "f"]
)
@pytest.mark.parametrize("shape", [(5, 3), (5, 5), (3,)])
def test_wrong_state_shape_is_a_clear_value_error(method, shape):
    dyn = CartPole()
    x = torch.zeros(shape)
    args = {
        "hamiltonian": (x, torch.zeros(shape)),
        "optimal_control": (x, torch.zeros(shape)),
        "optimal_disturbance": (x, torch.zeros(shape)),
        "dissipation_bound": (x,),
        "f": (x, torch.zeros(*shape[:-1], 1)),
    }[method]
    with pytest.raises(ValueError, match=r"CartPole expects states of shape \(\.\.\., 4\)"):
        getattr(dyn, method)(*args)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(cart_mass=0.0),
        dict(pole_mass=-0.1),
        dict(pole_length=float("nan")),
        dict(disturbance=(0.1, 0.1)),
        dict(disturbance=(0.1, -0.1, 0.1, 0.1)),
        dict(control_lo=(1.0,), control_hi=(-1.0,)),
        dict(control_lo=(-1.0, -1.0), control_hi=(1.0,)),
    ],
)
def test_cartpole_bad_params_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        CartPole(**kwargs)


@pytest.mark.parametrize(
    "kwargs", [dict(u_max=0.0), dict(u_max=-1.0), dict(disturbance=-0.1), dict(u_max=float("nan"))]
)
def test_double_integrator_bad_params_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        DoubleIntegrator(**kwargs)


def test_sizes_and_default_disturbance():
    dyn = RandomAffine()
    assert (dyn.state_dim, dyn.control_dim, dyn.disturbance_dim) == (3, 2, 2)

    class NoDisturbance(ControlAffineDynamics):
        state_names = ("p", "q")

        def f0(self, x):
            return torch.zeros_like(x)

        def G(self, x):
            return torch.ones(*x.shape[:-1], 2, 1, dtype=x.dtype)

    nd = NoDisturbance([-1.0], [1.0])
    assert nd.disturbance_dim == 2
    x = torch.zeros(7, 2, dtype=torch.float64)
    p = torch.tensor([[1.0, -3.0]], dtype=torch.float64).expand(7, 2)
    # H = max_u (1 - 3) u = 2; the zero disturbance box contributes nothing
    torch.testing.assert_close(nd.hamiltonian(x, p), torch.full((7,), 2.0, dtype=torch.float64))
    torch.testing.assert_close(nd.dissipation_bound(x), torch.ones(7, 2, dtype=torch.float64))


def test_affine_terms_fast_path_matches_torch():
    rng = np.random.default_rng(11)
    for dyn in (CartPole(pole_length=0.7, gear=3.0), DoubleIntegrator(disturbance=0.2)):
        for x in rng.uniform(-4, 4, (50, dyn.state_dim)):
            f0, G, D = dyn.affine_terms(x)
            xt = torch.tensor(x)
            np.testing.assert_allclose(f0, dyn.f0(xt).numpy(), rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(G, dyn.G(xt).numpy(), rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(D, dyn.D(xt).numpy(), rtol=1e-13, atol=1e-13)
        # numpy batches run through the same formulas
        xs = rng.uniform(-4, 4, (7, dyn.state_dim))
        np.testing.assert_allclose(dyn.f0(xs), dyn.f0(torch.tensor(xs)).numpy(), rtol=1e-13)
        assert dyn.G(xs).shape == (7, dyn.state_dim, dyn.control_dim)


def test_affine_terms_falls_back_for_torch_only_dynamics():
    class TorchOnly(DoubleIntegrator):
        def f0(self, x):
            return torch.stack([torch.sin(x[..., 1]), torch.zeros_like(x[..., 1])], -1)

    dyn = TorchOnly()
    f0, G, _ = dyn.affine_terms(np.array([0.0, 0.5]))
    np.testing.assert_allclose(f0, [math.sin(0.5), 0.0])
    np.testing.assert_allclose(G, [[0.0], [1.0]])


def test_f0_and_G_are_f0_and_G_on_every_kind_of_state():
    # CartPole shares its sines between the two (the filter's numpy RK4 over candidates),
    # with 0-d array constants on float64 numpy batches: the same numbers on every path
    rng = np.random.default_rng(4)
    for dyn in (CartPole(pole_length=0.7, gear=3.0), DoubleIntegrator(disturbance=0.2)):
        xs = rng.uniform(-4, 4, (9, dyn.state_dim))
        for x in (xs, xs.astype(np.float32), torch.tensor(xs)):
            f0, G = dyn.f0_and_G(x)
            assert (f0 == dyn.f0(x)).all() and (G == dyn.G(x)).all()
            assert f0.dtype == x.dtype and G.shape == (9, dyn.state_dim, 1)
        np.testing.assert_array_equal(dyn.f0(xs), dyn.f0(torch.tensor(xs)).numpy())
        f0, G, _ = dyn.affine_terms(xs[0])
        np.testing.assert_array_equal(f0, dyn.f0(xs)[0])
        np.testing.assert_array_equal(G, dyn.G(xs)[0])


def test_numpy_stacks_broadcast_a_constant_among_arrays():
    from deepra.dynamics import _np_stack

    a = np.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(_np_stack([a[:, 0], a[:, 1]], dim=-1), a)
    np.testing.assert_array_equal(_np_stack([a, 2 * a], dim=1), np.stack([a, 2 * a], 1))
    np.testing.assert_array_equal(_np_stack([a[:, 0], 1.0], dim=-1)[:, 1], np.ones(3))
