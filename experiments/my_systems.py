"""A user's own system, outside deepra: what ``docs/adding_a_system.md`` walks through.

Nothing here is registered anywhere. Configs name the class by import path
(``_target_: my_systems.DampedCart``, as in ``conf/problem/damped_cart.yaml``), files record
it that way, and the apps in ``experiments/`` import it from this folder (their own).
"""

from __future__ import annotations

from deepra.dynamics import ControlAffineDynamics, xp


class DampedCart(ControlAffineDynamics):
    """A cart on a rail with viscous drag: ``x' = v``, ``v' = -c v + u + d``, ``|u| <= u_max``."""

    state_names = ("x", "v")

    def __init__(self, drag: float = 0.5, u_max: float = 1.0, d_max: float = 0.05) -> None:
        if drag < 0 or u_max <= 0 or d_max < 0:
            raise ValueError("DampedCart needs drag >= 0, u_max > 0 and d_max >= 0")
        super().__init__([-u_max], [u_max], [-d_max], [d_max])
        self.drag = float(drag)

    def f0(self, x):
        ns = xp(x)  # torch for batches, numpy for arrays, math for the filter's single state
        return ns.stack([x[..., 1], -self.drag * x[..., 1]], dim=-1)

    def G(self, x):
        ns = xp(x)
        zero, one = ns.zeros_like(x[..., 0]), ns.ones_like(x[..., 0])
        return ns.stack([zero, one], dim=-1)[..., None]

    def D(self, x):  # the disturbance pushes like the control
        return self.G(x)


class Air3D(ControlAffineDynamics):
    """DeepReach's Air3D benchmark: two aircraft at one speed, in the evader's frame.

    State ``[x, y, psi]``: the pursuer's position relative to the evader and its relative
    heading (periodic). The evader turns at ``u`` (the control, ``|u| <= omega_max``), the
    pursuer at ``d`` (the disturbance, ``|d| <= omega_max``)::

        x'   = -v + v cos psi + u y
        y'   =      v sin psi - u x
        psi' = d - u

    The avoid set is ``|(x, y)| <= collision_radius`` (``conf/problem/air3d.yaml``). The
    defaults are DeepReach's public example (docs/neural.md, "Air3D").
    """

    state_names = ("x", "y", "psi")
    periodic_dims = (2,)

    def __init__(self, velocity: float = 0.6, omega_max: float = 3.0) -> None:
        if not velocity > 0 or not omega_max > 0:
            raise ValueError("Air3D needs velocity > 0 and omega_max > 0")
        super().__init__([-omega_max], [omega_max], [-omega_max], [omega_max])
        self.velocity, self.omega_max = float(velocity), float(omega_max)

    def f0(self, x):
        ns, v = xp(x), self.velocity
        psi = x[..., 2]
        return ns.stack([-v + v * ns.cos(psi), v * ns.sin(psi), ns.zeros_like(psi)], dim=-1)

    def G(self, x):  # the evader's turn rotates the frame
        ns = xp(x)
        return ns.stack([x[..., 1], -x[..., 0], -ns.ones_like(x[..., 0])], dim=-1)[..., None]

    def D(self, x):  # the pursuer's turn changes only the relative heading
        ns = xp(x)
        zero = ns.zeros_like(x[..., 0])
        return ns.stack([zero, zero, ns.ones_like(zero)], dim=-1)[..., None]
