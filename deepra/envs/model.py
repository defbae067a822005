"""The paper's modified cartpole as MuJoCo MJCF, built from the numbers of the analytic model.

One :class:`CartPoleParams` makes both the MuJoCo model (:meth:`CartPoleParams.mjcf`) and
the analytic :class:`deepra.dynamics.CartPole` (:meth:`CartPoleParams.dynamics`), so the
simulator and the model the safety filter trusts cannot drift apart.

Modifications of dm_control's suite cartpole (docs/reference.md): hinge and slider damping 0,
a massless pole with a point mass at the tip (an explicit ``<inertial>`` with a negligible
rotational inertia, so the analytic model is exact), gear 10 with ctrlrange [-1, 1],
slider range +-1.8 m, 0.01 s RK4 steps, contacts off.

Sign convention: ``qpos = [x, theta]``, ``qvel = [xdot, thetadot]``; the hinge turns about
MuJoCo's +y axis, so theta > 0 moves the tip towards +x: tip at ``(x + l sin th, l cos th)``
relative to the cart, theta = 0 upright.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import mujoco

from deepra.dynamics import CartPole

# Rotational inertia of the tip mass about its own centre. MuJoCo needs a positive
# inertia; 1e-10 kg m^2 changes the pole's inertia about the hinge by 1e-9 relative.
POINT_INERTIA = 1e-10
CART_HEIGHT = 1.0  # the rail's height above the floor (visual only; gravity acts along z)


@dataclass(frozen=True)
class CartPoleParams:
    """Physical and simulation numbers shared by the MJCF and the analytic model."""

    cart_mass: float = 1.0
    pole_mass: float = 0.1
    pole_length: float = 1.0
    gravity: float = 9.81
    gear: float = 10.0
    timestep: float = 0.01
    slider_range: float = 1.8

    def __post_init__(self) -> None:
        for name, v in asdict(self).items():
            if not (isinstance(v, int | float) and v > 0):
                raise ValueError(f"CartPoleParams.{name} must be a positive number, got {v!r}")

    @classmethod
    def from_dynamics(cls, dyn: CartPole, **sim: float) -> CartPoleParams:
        """The numbers of an existing analytic model, plus the simulation settings."""
        if not isinstance(dyn, CartPole):
            raise ValueError(f"expected deepra.dynamics.CartPole, got {type(dyn).__name__}")
        lo, hi = dyn.u_lo.tolist(), dyn.u_hi.tolist()
        if lo != [-1.0] or hi != [1.0]:
            # The MJCF's ctrlrange is [-1, 1]; a different control box would silently differ.
            raise ValueError(f"the simulator's control box is [-1, 1], the model has [{lo}, {hi}]")
        return cls(
            cart_mass=float(dyn.M),
            pole_mass=float(dyn.m),
            pole_length=float(dyn.l),
            gravity=float(dyn.g),
            gear=float(dyn.gear),
            **{k: float(v) for k, v in sim.items()},
        )

    @classmethod
    def from_config(cls, dynamics_cfg: Mapping[str, Any], **sim: float) -> CartPoleParams:
        """From a problem config's ``dynamics`` node (``name: cartpole``), via :class:`CartPole`."""
        from deepra.problem import dynamics_from_config

        return cls.from_dynamics(dynamics_from_config(dynamics_cfg), **sim)

    def dynamics(self, disturbance: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> CartPole:
        """The analytic model with these numbers (no disturbance by default)."""
        return CartPole(
            cart_mass=self.cart_mass,
            pole_mass=self.pole_mass,
            pole_length=self.pole_length,
            gravity=self.gravity,
            gear=self.gear,
            disturbance=disturbance,
        )

    def mjcf(self) -> str:
        """The MJCF text (deepra's own file, modelled on dm_control's cartpole layout)."""
        l, r = self.pole_length, self.slider_range
        rail = r + 0.2  # drawn a little longer than the travel, as the cart is 0.4 m wide
        return f"""<mujoco model="deepra-cartpole">
  <compiler angle="radian"/>
  <option timestep="{self.timestep!r}" integrator="RK4" gravity="0 0 {-self.gravity!r}">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient=".4 .4 .4" diffuse=".6 .6 .6"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".1 .2 .3" rgb2=".2 .3 .4"
             width="300" height="300" mark="edge" markrgb=".2 .3 .4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance=".2"/>
    <material name="self" rgba=".7 .5 .3 1"/>
    <material name="decoration" rgba=".3 .5 .7 1"/>
  </asset>
  <worldbody>
    <light name="light" pos="0 0 6"/>
    <camera name="fixed" pos="0 -4.5 1" xyaxes="1 0 0 0 0 1"/>
    <geom name="floor" pos="0 0 -.05" size="4 4 .2" type="plane" material="grid"/>
    <geom name="rail1" type="capsule" pos="0 .07 {CART_HEIGHT}" zaxis="1 0 0" size="0.02 {rail!r}"
          material="decoration" mass="0"/>
    <geom name="rail2" type="capsule" pos="0 -.07 {CART_HEIGHT}" zaxis="1 0 0" size="0.02 {rail!r}"
          material="decoration" mass="0"/>
    <body name="cart" pos="0 0 {CART_HEIGHT}">
      <joint name="slider" type="slide" axis="1 0 0" limited="true" range="{-r!r} {r!r}"
             damping="0" solreflimit=".08 1"/>
      <inertial pos="0 0 0" mass="{self.cart_mass!r}" diaginertia="0.01 0.01 0.01"/>
      <geom name="cart" type="box" size="0.2 0.15 0.1" material="self" mass="0"/>
      <body name="pole">
        <joint name="hinge" type="hinge" axis="0 1 0" damping="0"/>
        <!-- massless rod, point mass at the tip: only the explicit inertial counts -->
        <inertial pos="0 0 {l!r}" mass="{self.pole_mass!r}"
                  diaginertia="{POINT_INERTIA!r} {POINT_INERTIA!r} {POINT_INERTIA!r}"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 {l!r}" size="0.02" material="self"
              mass="0"/>
        <geom name="tip" type="sphere" pos="0 0 {l!r}" size="0.075" material="self" mass="0"/>
        <site name="tip" pos="0 0 {l!r}" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="slide" joint="slider" gear="{self.gear!r}" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""

    def build(self) -> mujoco.MjModel:
        """Compile the MJCF."""
        return mujoco.MjModel.from_xml_string(self.mjcf())
