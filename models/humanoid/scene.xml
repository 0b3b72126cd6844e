<!-- Scene for the humanoid: flat floor at z = 0 and a light. The floor's conaffinity="3"
     lets it touch both the foot boxes (contype 1) and the rest of the body (contype 2). -->
<mujoco model="humanoid scene">
  <include file="humanoid.xml"/>

  <statistic center="0 0 0.7" extent="1.6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20"/>
  </visual>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
      reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="spotlight" mode="targetbodycom" target="pelvis" pos="0 -2 4" exponent="20"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="1"
      conaffinity="3"/>
  </worldbody>
</mujoco>
