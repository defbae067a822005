"""``NeuralValue``: a trained value network behind the :class:`~deepra.value.ValueFunction` API.

Also the network file format: one ``torch.save`` dict with the problem config (grid bounds
included, since they fix the input normalisation), the model config, the weights and a
SHA-256 of the weights; training checkpoints add a ``training`` entry (optimiser, RNG
states, iteration). Writes are atomic (temporary file + ``os.replace``), so an interrupted
save never leaves a half-written file under the final name.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

import deepra
from deepra.checkpoint import atomic_torch_save, read_payload
from deepra.grid.grid import Grid
from deepra.neural.loss import derivatives
from deepra.neural.model import ModelConfig, ValueNetwork, squash
from deepra.problem import (
    ReachAvoidProblem,
    _plain,
    canonical_dynamics_config,
    problem_from_config,
    problem_key,
)
from deepra.value import ValueEvaluation, ValueFunction

FORMAT = "deepra.neural_value"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A network file is missing, corrupt, or was trained for another problem."""


def config_differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted paths where two plain config trees differ, with both values."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            path = f"{prefix}.{k}" if prefix else str(k)
            if k not in a or k not in b:
                out.append(f"{path}: {a.get(k, '<missing>')!r} vs {b.get(k, '<missing>')!r}")
            else:
                out += config_differences(a[k], b[k], path)
        return out
    if isinstance(a, list | tuple) and isinstance(b, list | tuple) and len(a) == len(b):
        out = []
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            out += config_differences(u, v, f"{prefix}[{i}]")
        return out
    return [] if a == b else [f"{prefix or '<root>'}: {a!r} vs {b!r}"]


def normalisation_bounds(problem_cfg: Mapping[str, Any]) -> tuple[list[float], list[float]]:
    """The problem's grid ``lo``/``hi`` (numbers parsed), which the network input is scaled by."""
    if "grid" not in problem_cfg:
        raise ValueError(
            "the problem config needs a 'grid' node (its lo/hi scale the network input)"
        )
    grid = Grid.from_config(problem_cfg["grid"])
    return list(grid.lo), list(grid.hi)


def build_network(
    problem_cfg: Mapping[str, Any], model_cfg: ModelConfig | Mapping[str, Any]
) -> ValueNetwork:
    """A freshly initialised network for a problem config (with its ``grid`` node)."""
    if not isinstance(model_cfg, ModelConfig):
        model_cfg = ModelConfig.from_config(model_cfg)
    problem = problem_from_config(problem_cfg)
    lo, hi = normalisation_bounds(problem_cfg)
    return ValueNetwork(problem, model_cfg, lo, hi)


def stored_problem(problem_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """A problem config (with its grid node) as network files record it: the dynamics by
    import path and parameters, so the file reloads in a fresh process."""
    cfg = _plain(dict(problem_cfg))
    cfg["dynamics"] = canonical_dynamics_config(cfg["dynamics"])
    return cfg


def _digest(state: Mapping[str, Tensor]) -> str:
    h = hashlib.sha256()
    for k in sorted(state):
        arr = state[k].detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str(arr.dtype).encode())
        h.update(memoryview(arr.reshape(-1).view(torch.uint8).numpy()))
    return h.hexdigest()


def atomic_save(payload: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """``torch.save`` to a temporary file beside ``path``, then rename over it."""
    return atomic_torch_save(dict(payload), path)


def save_network(
    model: ValueNetwork,
    problem_cfg: Mapping[str, Any],
    path: str | os.PathLike,
    metadata: Mapping[str, Any] | None = None,
    training: Mapping[str, Any] | None = None,
) -> Path:
    """Write a network file (a checkpoint when ``training`` is given)."""
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "deepra_version": deepra.__version__,
        "problem": stored_problem(problem_cfg),
        "model": model.config.to_config(),
        "dtype": str(model.dtype).removeprefix("torch."),
        "state_dict": state,
        "sha256": _digest(state),
        "metadata": _plain(dict(metadata or {})),
    }
    if training is not None:
        payload["training"] = dict(training)
    return atomic_save(payload, path)


def read_network_file(path: str | os.PathLike) -> dict[str, Any]:
    """The checked payload of a network file; a clear ``CheckpointError`` otherwise."""
    path = Path(path)
    payload = read_payload(path, FORMAT, FORMAT_VERSION, "network file", CheckpointError)
    try:
        state = payload["state_dict"]
        ok = _digest(state) == payload["sha256"]
        _ = payload["problem"], payload["model"], payload["dtype"]
    except (KeyError, TypeError, AttributeError, RuntimeError) as e:
        raise CheckpointError(f"{path} has malformed contents: {e!r}") from None
    if not ok:
        raise CheckpointError(f"{path} is corrupt: its weights do not match the stored checksum")
    return payload


def network_from_payload(
    payload: Mapping[str, Any], path: str | os.PathLike = "<memory>"
) -> ValueNetwork:
    try:
        model = build_network(payload["problem"], payload["model"])
        model = model.to(getattr(torch, payload["dtype"]))
        model.load_state_dict(payload["state_dict"])
    except (ValueError, TypeError, RuntimeError, AttributeError) as e:
        raise CheckpointError(f"{path}: cannot rebuild the network: {e}") from None
    return model


def check_problem(
    stored: Mapping[str, Any],
    expected: ReachAvoidProblem | Mapping[str, Any],
    where: str,
) -> None:
    """Raise a ``CheckpointError`` naming each difference between the two problems."""
    try:
        have = problem_key(stored)
    except ValueError as e:
        raise CheckpointError(f"{where}: cannot read its problem: {e}") from None
    diff = config_differences(have, problem_key(expected))
    if diff:
        raise CheckpointError(
            f"{where} was trained for a different problem (stored vs given): " + "; ".join(diff)
        )


class NeuralValue(ValueFunction):
    """``V(x, t) - delta`` of a trained :class:`ValueNetwork`, batched.

    ``t < -horizon`` gives the frozen ``V(x, -horizon)`` with ``dV/dt = 0`` (and ``t > 0`` the
    terminal value, also with ``dV/dt = 0``). ``delta`` shifts the level set for certification:
    ``V - delta >= 0`` is the set that is claimed safe. Evaluation runs in chunks of
    ``batch_size`` states on the model's device; results come back in ``x``'s dtype and device.
    """

    def __init__(
        self,
        model: ValueNetwork,
        delta: float = 0.0,
        metadata: Mapping[str, Any] | None = None,
        batch_size: int = 65536,
        safety_clamp: bool = True,
    ) -> None:
        self.model = model
        # V <= g holds for the true value of every mode (the VI's first term); a network can
        # break it, e.g. call states inside the failure set safe, so it is imposed here
        self.safety_clamp = bool(safety_clamp)
        self.problem = model.problem
        self.state_dim = model.state_dim
        self.horizon = model.horizon
        self.delta = float(delta)
        self.squash = model.config.squash  # the network learned c tanh(V / c), if set
        # ... for a rescaled target, if set: values with the truth's zero set, not its size
        self.target_scale = model.config.target_scale
        self.metadata = dict(metadata or {})
        self.batch_size = int(batch_size)

    def with_delta(self, delta: float) -> NeuralValue:
        """The same network with another level offset."""
        return NeuralValue(self.model, delta, self.metadata, self.batch_size, self.safety_clamp)

    # --- evaluation -----------------------------------------------------------------------
    def _prepare(self, x: Tensor, t: Tensor | float) -> tuple[Tensor, Tensor, Tensor]:
        x, t = self._check_inputs(x, t)
        xf = x.reshape(-1, self.state_dim).to(self.model.device)
        tf = t.reshape(-1).to(self.model.device)
        # outside [-T, 0] the value is frozen in time, so no time derivative there
        inside = (tf >= -self.horizon) & (tf <= 0)
        return xf, tf.clamp(-self.horizon, 0.0), inside

    def value(self, x: Tensor, t: Tensor | float) -> Tensor:
        """``V - delta`` only: no autograd, so cheaper than :meth:`evaluate`."""
        xf, tc, _ = self._prepare(x, t)
        with torch.no_grad():
            out = torch.cat(
                [
                    self.model(xf[s : s + self.batch_size], -tc[s : s + self.batch_size])
                    for s in range(0, xf.shape[0], self.batch_size)
                ]
            )
        if self.safety_clamp:
            out = torch.minimum(out, self._safety(xf, grad=False)[0].to(out.dtype))
        x = torch.as_tensor(x)
        return (out - self.delta).reshape(x.shape[:-1]).to(device=x.device, dtype=out.dtype)

    def values_at(self, x: np.ndarray, t: float) -> np.ndarray:
        """``V - delta`` at ``K`` states ``(K, n)`` at one time: one batched no-grad pass."""
        return self.value(torch.as_tensor(x), float(t)).cpu().numpy().astype(np.float64)

    def _safety(self, x: Tensor, grad: bool) -> tuple[Tensor, Tensor | None]:
        """``g(x)`` (squashed like the network's values) and, with ``grad``, its gradient."""
        if not grad:
            with torch.no_grad():
                return squash(self.problem.safety_function(x), self.squash), None
        xg = x.detach().requires_grad_(True)
        with torch.enable_grad():
            g = squash(self.problem.safety_function(xg), self.squash)
            (gg,) = torch.autograd.grad(g.sum(), xg)
        return g.detach(), gg

    def evaluate(self, x: Tensor, t: Tensor | float) -> ValueEvaluation:
        xf, tc, inside = self._prepare(x, t)
        vals, dts, grads = [], [], []
        for s in range(0, xf.shape[0], self.batch_size):
            d = derivatives(
                self.model, xf[s : s + self.batch_size], tc[s : s + self.batch_size], False
            )
            vals.append(d.value.detach())
            dts.append(d.dvdt.detach())
            grads.append(d.grad.detach())
        x = torch.as_tensor(x)
        batch, dev = x.shape[:-1], x.device
        value, dvdt, grad = torch.cat(vals), torch.cat(dts), torch.cat(grads)
        if self.safety_clamp:
            g, gg = self._safety(xf, grad=True)
            below = g.to(value.dtype) < value
            value = torch.where(below, g.to(value.dtype), value)
            dvdt = torch.where(below, torch.zeros_like(dvdt), dvdt)
            grad = torch.where(below.unsqueeze(-1), gg.to(grad.dtype), grad)
        value = value - self.delta
        dvdt = torch.where(inside, dvdt, torch.zeros_like(value))
        return ValueEvaluation(
            value=value.reshape(batch).to(dev),
            dvdt=dvdt.reshape(batch).to(dev),
            grad=grad.reshape(*batch, self.state_dim).to(dev),
        )

    def evaluate_one(self, x: np.ndarray, t: float) -> tuple[float, float, np.ndarray]:
        """One state ``(n,)`` at one time: ``(V - delta, dV/dt, grad V)``, float64.

        The filter calls this every control step, so the network part runs in numpy with
        forward-mode derivatives (no autograd graph, no torch dispatch per layer); only the
        terminal term of a ``boundary: construction`` network goes through torch autograd.
        """
        x = np.asarray(x, dtype=np.float64).reshape(self.state_dim)
        t = float(t)
        if not (np.isfinite(x).all() and np.isfinite(t)):
            raise ValueError(f"{type(self).__name__} got non-finite states or times")
        inside = -self.horizon <= t <= 0.0
        tau = min(max(-t, 0.0), self.horizon)
        nn_v, nn_d = self._numpy_network(x, tau)  # NN and d NN / d(x, tau)
        cfg = self.model.config
        if cfg.boundary == "loss":
            v, grad, dv_dtau = nn_v, nn_d[:-1], nn_d[-1]
        else:
            xt = torch.as_tensor(x).reshape(1, -1).requires_grad_(True)
            with torch.enable_grad():
                v0_t = self.model.terminal(xt)
                (g0,) = torch.autograd.grad(v0_t.sum(), xt)
            v0, g0 = float(v0_t.detach()), g0[0].numpy()
            w, dw = 1.0, 0.0
            if cfg.terminal_decay is not None:
                k = cfg.terminal_decay * self.horizon
                w = float(np.exp(-tau / k))
                dw = -w / k
            v = w * v0 + tau * nn_v
            grad = w * g0 + tau * nn_d[:-1]
            dv_dtau = dw * v0 + nn_v + tau * nn_d[-1]
        cap = self.model.cap
        if cap is not None and v > cap:  # clamped: flat there, as torch's clamp
            v, dv_dtau, grad = cap, 0.0, np.zeros_like(np.asarray(grad, dtype=np.float64))
        if self.safety_clamp:
            xt = torch.as_tensor(x).reshape(1, -1)
            if float(self._safety(xt, grad=False)[0]) < v:  # the gradient only when clamped
                g, gg = self._safety(xt, grad=True)
                v, dv_dtau, grad = float(g), 0.0, gg[0].numpy()
        dvdt = -dv_dtau if inside else 0.0
        return float(v) - self.delta, float(dvdt), np.asarray(grad, dtype=np.float64)

    def _numpy_network(self, x: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
        """``s NN(x, tau)`` and its derivatives in ``(x_1 .. x_n, tau)``, in float64 numpy."""
        m = self.model
        version = sum(p._version for p in m.parameters())  # weights changed since cached?
        if (
            getattr(self, "_np_version", None) != version
            or getattr(self, "_np_owner", None) is not m
        ):
            layers = [*m.net.hidden, m.net.out]
            self._np_layers = [
                (la.weight.detach().double().cpu().numpy(), la.bias.detach().double().cpu().numpy())
                for la in layers
            ]
            self._np_centre = m.centre.detach().double().cpu().numpy()
            self._np_half = m.half_width.detach().double().cpu().numpy()
            self._np_version, self._np_owner = version, m
        n, cfg = self.state_dim, m.config
        cols, jac = [], []

        def feature(value: float, i: int, slope: float) -> None:
            cols.append(value)
            row = np.zeros(n + 1)
            row[i] = slope
            jac.append(row)

        if cfg.input == "features":
            for i in m.plain:
                z, dz = (x[i] - self._np_centre[i]) / self._np_half[i], 1 / self._np_half[i]
                s = 0.0 if m.stretch is None else m.stretch[i] / 2
                if s > 0:  # the encoding's sinh stretch, as ValueNetwork.encode
                    k = np.sinh(s)
                    z, dz = np.arcsinh(z * k) / s, dz * k / (s * np.sqrt(1 + (z * k) ** 2))
                feature(z, i, dz)
            for i in m.periodic:
                feature(np.sin(x[i]), i, np.cos(x[i]))
                feature(np.cos(x[i]), i, -np.sin(x[i]))
        else:
            for i in range(n):
                if i in m.periodic:
                    scale = cfg.angle_margin * np.pi
                    wrapped = np.remainder(x[i] + np.pi, 2 * np.pi) - np.pi
                    feature(wrapped / scale, i, 1 / scale)
                else:
                    feature((x[i] - self._np_centre[i]) / self._np_half[i], i, 1 / self._np_half[i])
        feature(2 * tau / self.horizon - 1, n, 2 / self.horizon)
        z, J = np.array(cols), np.array(jac)
        omega = m.net.omega_0
        for W, b in self._np_layers[:-1]:
            pre = omega * (W @ z + b)
            J = (omega * np.cos(pre))[:, None] * (W @ J)
            z = np.sin(pre)
        W, b = self._np_layers[-1]
        s = cfg.output_scale
        return float(s * (W @ z + b)[0]), s * (W @ J)[0]

    # --- files ----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike, problem_cfg: Mapping[str, Any]) -> Path:
        """Write the network (``problem_cfg`` with its grid node, as it was trained)."""
        meta = {**self.metadata, "delta": self.delta}
        return save_network(self.model, problem_cfg, path, metadata=meta)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        problem: ReachAvoidProblem | Mapping[str, Any] | None = None,
        device: str | torch.device = "cpu",
        delta: float | None = None,
    ) -> NeuralValue:
        """Load a network file (final value or checkpoint).

        With ``problem`` (a problem or its config), refuse a network trained for another
        problem with a ``CheckpointError`` (a ``ValueError``) that names each difference.
        ``delta`` defaults to the one stored with the network (0 for checkpoints).
        """
        payload = read_network_file(path)
        if problem is not None:
            check_problem(payload["problem"], problem, str(path))
        model = network_from_payload(payload, path).to(device).eval()
        model.requires_grad_(False)
        meta = dict(payload.get("metadata") or {})
        meta["path"] = str(path)
        meta["problem_config"] = payload["problem"]
        stored_delta = float(meta.pop("delta", 0.0))
        return cls(model, stored_delta if delta is None else delta, meta)

    def __repr__(self) -> str:
        c = self.model.config
        return (
            f"NeuralValue(SIREN {c.depth}x{c.width}, omega_0 {c.omega_0:g}, input {c.input}, "
            f"boundary {c.boundary}, horizon {self.horizon:g}, delta {self.delta:g})"
        )
