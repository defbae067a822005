"""``V``, ``dV/dt`` and ``grad_x V`` of a :class:`ValueNetwork`, by four exact routes.

The losses need the network's input derivatives, and while training the gradient of a loss
built from them with respect to the parameters (``create_graph=True``). The routes give the
same numbers up to float rounding (``tests/neural/test_derivatives.py``, to 1e-10 in
float64 against ``torch.autograd.grad`` for every model configuration):

* ``autograd``: ``torch.autograd.grad`` with ``create_graph``; the parameter gradient is a
  double backward.
* ``reverse``: the SIREN's backward pass written out as plain tensor operations,
  ``g_{l-1} = (g_l * omega cos(pre_l)) W_l``, so the parameter gradient is an ordinary
  first-order backward (and the whole step traces under ``torch.compile``, which refuses a
  double backward). The same matrix products as ``autograd``.
* ``tangent``: forward mode by hand: alongside each activation the derivatives of the
  layer's output with respect to the ``n + 1`` inputs (``dh = omega cos(pre) * (W dz)``).
  It needs ``n + 1`` matrix products per layer where a reverse pass needs one, so on a CPU
  it is slower than both reverse routes (``docs/neural.md``); kept as an independent check
  and for a device where the products are not the bottleneck.
* ``jvp``: ``torch.func.jvp`` over the whole model, vectorised over the ``n + 1`` input
  directions with ``torch.func.vmap``: forward mode by torch.

The hand-written routes cover everything :meth:`ValueNetwork.forward` does: both input
encodings (features with sin/cos and the sinh stretch; raw with the wrapped, scaled
angles), the time scaling, ``boundary: construction`` with or without the terminal decay,
``boundary: loss``, ``output_scale`` and the value cap (flat above it, as ``torch.clamp``'s
gradient), squash and target scale (both live in the terminal value). The terminal value
``V0 = min(l, g)`` comes from the problem's sets, which may be any user code, so its
gradient is taken by a first-order reverse pass (``torch.func.grad``): ``V0`` has no
parameters, so no double backward is needed for it. A model whose class changes ``forward``
or ``encode`` (not deepra's own) goes to ``autograd``, with a warning that says so.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from deepra.neural.model import Siren, ValueNetwork, time_feature, time_feature_slope

ROUTES = ("autograd", "reverse", "tangent", "jvp")


@dataclass(frozen=True)
class Derivatives:
    """``V``, ``dV/dt`` and ``grad_x V`` at a batch, shapes ``(N,)``, ``(N,)``, ``(N, n)``."""

    value: Tensor
    dvdt: Tensor
    grad: Tensor


def derivatives(
    model: ValueNetwork, x: Tensor, t: Tensor, create_graph: bool, route: str = "autograd"
) -> Derivatives:
    """``V`` and its exact derivatives in ``x`` and ``t`` (``tau = -t``) by ``route``.

    With ``create_graph`` the results carry the graph to the parameters (for a loss built
    from them); without it they are detached.
    """
    if route not in ROUTES:
        raise ValueError(f"unknown derivatives route {route!r}; expected one of {ROUTES}")
    if route != "autograd":
        reason = unsupported(model)
        if reason is not None:
            warnings.warn(
                f"derivatives route {route!r} falls back to autograd: {reason}", stacklevel=2
            )
            route = "autograd"
    if route == "autograd":
        return autograd_derivatives(model, x, t, create_graph)
    if route == "jvp":
        return jvp_derivatives(model, x, t, create_graph)
    network = reverse_network if route == "reverse" else tangent_network
    with torch.set_grad_enabled(create_graph):
        return _assemble(model, x.detach(), (-t).detach(), network)


def unsupported(model: object) -> str | None:
    """Why the hand-written routes cannot differentiate ``model`` (None: they can)."""
    if not isinstance(model, ValueNetwork):
        return f"{type(model).__name__} is not a deepra.neural.model.ValueNetwork"
    for name in ("forward", "encode", "cap"):
        if getattr(type(model), name) is not getattr(ValueNetwork, name):
            return f"{type(model).__name__} overrides ValueNetwork.{name}"
    if type(model.net).forward is not Siren.forward:
        return f"its network {type(model.net).__name__} overrides Siren.forward"
    return None


def autograd_derivatives(
    model: ValueNetwork, x: Tensor, t: Tensor, create_graph: bool
) -> Derivatives:
    """The reference route: ``torch.autograd.grad`` (a double backward while training)."""
    x = x.detach().requires_grad_(True)
    t = t.detach().requires_grad_(True)
    with torch.enable_grad():
        v = model(x, -t)
        gx, gt = torch.autograd.grad(v.sum(), (x, t), create_graph=create_graph)
    if not create_graph:
        v = v.detach()
    return Derivatives(v, gt, gx)


def jvp_derivatives(model: ValueNetwork, x: Tensor, t: Tensor, create_graph: bool) -> Derivatives:
    """``torch.func.jvp`` along each of the ``n + 1`` input directions (``vmap`` over them)."""
    from torch.func import jvp, vmap

    x, t = x.detach(), t.detach()
    n = x.shape[-1]
    eye = torch.eye(n + 1, dtype=x.dtype, device=x.device)

    def along(e: Tensor) -> tuple[Tensor, Tensor]:
        return jvp(lambda xx, tt: model(xx, -tt), (x, t), (e[:n].expand_as(x), e[n].expand_as(t)))

    with torch.set_grad_enabled(create_graph):
        v, d = vmap(along, out_dims=(None, 0))(eye)
    return Derivatives(v, d[n], d[:n].movedim(0, -1))


# --- the hand-written routes ----------------------------------------------------------------
# Each gives ``(NN, d NN / d(x, tau))`` of the SIREN output, shapes ``(N,)`` and ``(N, n + 1)``,
# in the model's dtype, from the encoded input ``z`` and its Jacobian ``J`` ``(N, n + 1, n_in)``.
Network = Callable[[Siren, Tensor, Tensor], tuple[Tensor, Tensor]]


def reverse_network(net: Siren, z: Tensor, jac: Tensor) -> tuple[Tensor, Tensor]:
    """One forward pass, then the backward pass of ``NN`` to its input, by hand."""
    omega = net.omega_0
    slopes = []  # d sin(pre) / d (W z + b) = omega cos(pre) of each sine layer
    h = z
    for layer in net.hidden:
        pre = omega * layer(h)
        h = torch.sin(pre)
        slopes.append(omega * torch.cos(pre))
    value = net.out(h).squeeze(-1)
    g = net.out.weight  # (1, width): d NN / d h_L for every state
    for layer, slope in zip(reversed(net.hidden), reversed(slopes), strict=True):
        g = (g * slope) @ layer.weight
    return value, (jac * g.unsqueeze(-2)).sum(-1)


def tangent_network(net: Siren, z: Tensor, jac: Tensor) -> tuple[Tensor, Tensor]:
    """Forward mode by hand: ``dh = omega cos(pre) * (W dz)`` for the ``n + 1`` inputs."""
    omega = net.omega_0
    h, dh = z, jac  # (N, n_in) and (N, n + 1, n_in)
    for layer in net.hidden:
        pre = omega * layer(h)
        dpre = omega * (dh @ layer.weight.t())
        h = torch.sin(pre)
        dh = torch.cos(pre).unsqueeze(-2) * dpre
    value = net.out(h).squeeze(-1)
    return value, (dh @ net.out.weight.t()).squeeze(-1)


def encode_jacobian(model: ValueNetwork, x: Tensor, tau: Tensor) -> tuple[Tensor, Tensor]:
    """``model.encode(x, tau)`` ``(N, n_in)`` and its Jacobian in ``(x, tau)`` as
    ``(N, n + 1, n_in)``, in the model's dtype (mirrors :meth:`ValueNetwork.encode`)."""
    dt = model.dtype
    x = x.to(dt)
    n = model.state_dim
    centre, half = model.centre.to(dt), model.half_width.to(dt)
    eye = torch.eye(n + 1, dtype=dt, device=x.device)
    cols: list[Tensor] = []
    rows: list[Tensor] = []  # per encoded column: d column / d (x, tau), (N, n + 1)

    def column(value: Tensor, i: int, slope: Tensor | float) -> None:
        cols.append(value)
        slope = torch.as_tensor(slope, dtype=dt, device=x.device)
        rows.append(slope.unsqueeze(-1) * eye[i])

    if model.config.input == "features":
        for i in model.plain:
            z = (x[..., i] - centre[i]) / half[i]
            slope: Tensor | float = 1 / half[i]
            s = 0.0 if model.stretch is None else model.stretch[i] / 2
            if s > 0:  # z = asinh(z sinh s) / s: slope sinh(s) / (s sqrt(1 + (z sinh s)^2))
                q = z * math.sinh(s)
                slope = slope * (math.sinh(s) / s) * torch.rsqrt(q * q + 1)
                z = torch.asinh(q) / s
            column(z, i, slope)
        for i in model.periodic:
            sin, cos = torch.sin(x[..., i]), torch.cos(x[..., i])
            column(sin, i, cos)
            column(cos, i, -sin)
    else:
        scale = model.config.angle_margin * math.pi
        for i in range(n):
            if i in model.periodic:  # the wrap has slope 1 (the network never sees its jumps)
                w = torch.remainder(x[..., i] + math.pi, 2 * math.pi) - math.pi
                column(w / scale, i, 1 / scale)
            else:
                column((x[..., i] - centre[i]) / half[i], i, 1 / half[i])
    u = tau.to(dt) / model.horizon
    stretch = model.config.time_stretch
    column(time_feature(u, stretch), n, time_feature_slope(u, stretch) / model.horizon)
    z = torch.stack(cols, dim=-1)
    shape = (*z.shape[:-1], n + 1)
    jac = torch.stack([r.expand(shape) for r in rows], dim=-1)
    return model.fourier(z, jac)


def terminal_and_gradient(model: ValueNetwork, x: Tensor) -> tuple[Tensor, Tensor]:
    """``V0(x)`` and ``grad V0`` by a first-order reverse pass (any user's sets; ``V0`` has no
    parameters, so the parameter gradient of a loss needs no graph through it).

    ``torch.func.grad`` rather than ``torch.autograd.grad``: the same formulas, and
    ``torch.compile`` traces it where ``autograd.grad`` breaks the graph.
    """
    from torch.func import grad_and_value

    def total(xx: Tensor) -> tuple[Tensor, Tensor]:
        v0 = model.terminal(xx)
        return v0.sum(), v0.detach()

    g0, (_, v0) = grad_and_value(total, has_aux=True)(x.detach())
    return v0, g0


def _assemble(model: ValueNetwork, x: Tensor, tau: Tensor, network: Network) -> Derivatives:
    """What :meth:`ValueNetwork.forward` does after the SIREN, with its derivatives."""
    cfg = model.config
    z, jac = encode_jacobian(model, x, tau)
    nn_v, nn_d = network(model.net, z, jac)
    s = cfg.output_scale
    nn_v, nn_d = s * nn_v.to(x.dtype), s * nn_d.to(x.dtype)
    if cfg.boundary == "construction":
        # V = w V0 + tau NN, w = exp(-tau / (k T)) or 1
        tau = tau.to(x.dtype)
        v0, g0 = terminal_and_gradient(model, x)
        if cfg.terminal_decay is not None:
            k = cfg.terminal_decay * model.horizon
            w = torch.exp(-tau / k)
            v0_w, g0_w, dw_v0 = v0 * w, g0 * w.unsqueeze(-1), -(v0 * w) / k
        else:
            v0_w, g0_w, dw_v0 = v0, g0, torch.zeros_like(v0)
        value = v0_w + tau * nn_v
        grad = g0_w + tau.unsqueeze(-1) * nn_d[..., :-1]
        dvdtau = dw_v0 + nn_v + tau * nn_d[..., -1]
    else:
        value, grad, dvdtau = nn_v, nn_d[..., :-1], nn_d[..., -1]
    cap = model.cap
    if cap is not None:  # torch.clamp's gradient: passed where V <= cap, zero above
        keep = (value <= cap).to(value.dtype)
        value = torch.clamp(value, max=cap)
        grad, dvdtau = grad * keep.unsqueeze(-1), dvdtau * keep
    return Derivatives(value, -dvdtau, grad)
