"""Inline MJCF scenes for collision avoidance (tests and ``benchmarks/bench_oneshot.py``):
an arm between a floor and a box, and two arms facing each other."""

from __future__ import annotations

# An arm between a floor and a box.
ARM = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <geom name="box" type="box" pos="0.35 0 0.5" size="0.05 0.05 0.05"/>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" axis="0 0 1" range="-3 3"/>
      <geom name="g1" type="capsule" fromto="0 0 0 0 0 0.3" size="0.04"/>
      <body name="l2" pos="0 0 0.3">
        <joint name="j2" axis="0 1 0" range="-2 2"/>
        <geom name="g2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.035"/>
        <body name="l3" pos="0.3 0 0">
          <joint name="j3" axis="0 1 0" range="-2.5 2.5"/>
          <geom name="g3" type="box" pos="0.12 0 0" size="0.12 0.03 0.03"/>
          <site name="tip" pos="0.25 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def _arm_body(prefix: str, x: float, yaw: float) -> str:
    return f"""
    <body name="{prefix}base" pos="{x} 0 0.05" euler="0 0 {yaw}">
      <joint name="{prefix}j1" axis="0 0 1" range="-3 3"/>
      <geom name="{prefix}g1" type="cylinder" size="0.05 0.05"/>
      <body name="{prefix}l2" pos="0 0 0.05">
        <joint name="{prefix}j2" axis="0 1 0" range="-2 2"/>
        <geom name="{prefix}g2" type="capsule" fromto="0 0 0 0.3 0 0.1" size="0.03"/>
        <body name="{prefix}l3" pos="0.3 0 0.1">
          <joint name="{prefix}j3" axis="0 1 0" range="-2.5 2.5"/>
          <geom name="{prefix}g3" type="capsule" fromto="0 0 0 0.25 0 0" size="0.03"/>
          <body name="{prefix}l4" pos="0.25 0 0">
            <joint name="{prefix}j4" axis="1 0 0" range="-3 3"/>
            <geom name="{prefix}g4" type="box" pos="0.04 0 0" size="0.04 0.03 0.02"/>
            <site name="{prefix}tip" pos="0.08 0 0"/>
          </body>
        </body>
      </body>
    </body>"""


# Two arms facing each other, 0.8 m apart.
TWO_ARMS = f"""
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    {_arm_body("a_", -0.4, 0)}
    {_arm_body("b_", 0.4, 180)}
  </worldbody>
</mujoco>"""

A_GEOMS = ["a_g2", "a_g3", "a_g4"]
B_GEOMS = ["b_g2", "b_g3", "b_g4"]
