<!-- Gym's CartPole as a MuJoCo model (constants: shared/REFERENCE.md, Gymnasium 1.4 classic_control/cartpole.py).

  Physics, exactly the system behind Gym's equations:
    g = 9.8 m/s^2; cart 1.0 kg on a frictionless slider; pole a uniform thin rod
    of 0.1 kg and 1.0 m (half-length l = 0.5 m) on a frictionless hinge, whose
    inertia about its centre is the thin rod's, m(2l)^2/12 = 0.008333 kg m^2,
    set explicitly so the visual capsule does not change it.
  Integration: RK4 at 0.01 s, two physics steps per 0.02 s action: RK4 at 0.02 s
    gives 5e-6 rad against the fine solution over 50 steps, 0.01 s gives 3e-7.
  Degrees of freedom: slider x, then hinge theta (theta > 0 leans toward +x).
  Nothing collides (contype 0): Gym's system has no contacts, the track is drawn only.
-->
<mujoco model="pgmj_cartpole">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".1 .2 .3" rgb2=".2 .3 .4" width="300" height="300" mark="edge" markrgb=".2 .3 .4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance=".2"/>
    <material name="track" rgba=".55 .55 .6 1"/>
    <material name="limit" rgba=".9 .25 .2 1"/>
    <material name="cart" rgba=".7 .5 .3 1"/>
    <material name="pole" rgba=".9 .85 .3 1"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light name="light" pos="0 -2 6" dir="0 0.3 -1"/>
    <geom name="floor" type="plane" pos="0 0 -0.3" size="4 2 0.1" material="grid"/>
    <!-- The track runs to +-3.2 m, visibly past Gym's +-2.4 m termination, marked in red. -->
    <geom name="rail_front" type="capsule" fromto="-3.2 -0.07 0 3.2 -0.07 0" size="0.015" material="track"/>
    <geom name="rail_back" type="capsule" fromto="-3.2 0.07 0 3.2 0.07 0" size="0.015" material="track"/>
    <geom name="limit_left" type="box" pos="-2.4 0 -0.02" size="0.01 0.12 0.06" material="limit"/>
    <geom name="limit_right" type="box" pos="2.4 0 -0.02" size="0.01 0.12 0.06" material="limit"/>
    <camera name="fixed" pos="0 -6 0.6" xyaxes="1 0 0 0 0.1 1" fovy="45"/>
    <camera name="lookat" mode="targetbodycom" target="cart" pos="0 -3 1.2"/>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" damping="0" frictionloss="0" armature="0"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.01 0.01 0.01"/>
      <geom name="cart" type="box" size="0.2 0.12 0.06" material="cart"/>
      <camera name="follow" mode="track" pos="0 -3 0.6" xyaxes="1 0 0 0 0.1 1"/>
      <body name="pole">
        <joint name="hinge" type="hinge" axis="0 1 0" damping="0" frictionloss="0" armature="0"/>
        <inertial pos="0 0 0.5" mass="0.1" diaginertia="0.0083333333333333 0.0083333333333333 1e-9"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 1" size="0.025" material="pole"/>
        <site name="tip" pos="0 0 1" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- Gym's force_mag: the agent's push, in newtons, on the cart. -->
    <motor name="push" joint="slider" gear="1" ctrlrange="-10 10"/>
  </actuator>
</mujoco>
