<!--
  Stand-alone scene for viewing and compile tests: the Q6155-E hanging under a still bracket at sea
  (python -m mujoco.viewer models/q6155e/scene.xml). The twin itself assembles its physics in Python
  (twin/plant/model.py, dm_control.mjcf) so that a scenario can set the mount and parameters.

  The body "scenery" is the world the camera renders (twin/sensors/camera.py builds its render-only model from
  this file: it drops the bracket, adds a rig that carries the tele and wide cameras and copies the twin's
  camera pose onto it each frame). Everything in it is visual: static geoms, contype/conaffinity 0, no joints,
  so it cannot change any physics. World frame as in the twin: x north, y west, z up; the scenery's origin is
  the sea surface, 4 m below the twin's base origin (the twin's own sea plane, twin/plant/model.py).

  Content at tele range (HFOV 2.36 deg: 8.2 m across at 200 m, 2.9 m at 70 m):
    buoy_north / buoy_east : on the line of sight of `boat` / `boat-abeam` (camera 6.9 m above the sea, looking
                             5 deg down: the axis meets the buoy ~0.8 m above the water at 69 m).
    vessel_north / vessel_east : 30 m long, broadside at 200 m, seen by the level scenarios (`shakespear`,
                             `robot-arm`: the camera 3.9-4.5 m above the sea sees the hull top and bridge).
  Random-dot textures (MuJoCo builtin mark="random") give every surface high-frequency, non-periodic content so
  that phase correlation between frames locks (twin/evaluation/image_motion.py); the sky box carries faint
  dots too (at infinity: no parallax).
-->
<mujoco model="q6155e_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <!-- Clip planes relative to the extent (10 m): near 5 cm (the wide view sees the deck), far 10 km (the
       horizon; the sea plane is drawn to zfar). -->
  <statistic extent="10" center="0 0 0"/>
  <visual>
    <map znear="0.005" zfar="1000" haze="0.15"/>
    <quality shadowsize="0"/>
    <global offwidth="1920" offheight="1080"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>
  <asset>
    <model name="q6155e" file="gimbal.xml"/>
    <texture name="sky" type="skybox" builtin="gradient" width="512" height="512" rgb1="0.62 0.74 0.90"
             rgb2="0.36 0.48 0.68" mark="random" random="0.06" markrgb="0.70 0.79 0.92"/>
    <texture name="sea" type="2d" builtin="flat" width="512" height="512" rgb1="0.10 0.22 0.33"
             mark="random" random="0.3" markrgb="0.22 0.38 0.50"/>
    <material name="sea" texture="sea" texrepeat="0.05 0.05" texuniform="true" specular="0.1" reflectance="0"/>
    <texture name="hull" type="2d" builtin="flat" width="256" height="256" rgb1="0.20 0.22 0.25"
             mark="random" random="0.35" markrgb="0.55 0.52 0.48"/>
    <material name="hull" texture="hull" texrepeat="0.08 0.08" texuniform="true"/>
    <texture name="paint" type="2d" builtin="flat" width="256" height="256" rgb1="0.92 0.92 0.88"
             mark="random" random="0.3" markrgb="0.45 0.45 0.50"/>
    <material name="paint" texture="paint" texrepeat="0.08 0.08" texuniform="true"/>
    <texture name="buoy_red" type="2d" builtin="flat" width="128" height="128" rgb1="0.85 0.12 0.10"
             mark="random" random="0.3" markrgb="0.45 0.05 0.05"/>
    <material name="buoy_red" texture="buoy_red" texrepeat="0.2 0.2" texuniform="true"/>
    <texture name="buoy_white" type="2d" builtin="flat" width="128" height="128" rgb1="0.95 0.95 0.92"
             mark="random" random="0.3" markrgb="0.55 0.55 0.60"/>
    <material name="buoy_white" texture="buoy_white" texrepeat="0.2 0.2" texuniform="true"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <default>
    <default class="scenery">
      <geom contype="0" conaffinity="0" group="0" mass="0"/>
      <default class="hull">
        <geom type="box" material="hull"/>
      </default>
      <default class="paint">
        <geom type="box" material="paint"/>
      </default>
      <default class="window">
        <geom type="box" rgba="0.05 0.07 0.10 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <light name="sun" pos="0 0 100" dir="0.3 0.2 -1" directional="true" diffuse="0.7 0.7 0.65" castshadow="false"/>
    <body name="scenery" pos="0 0 -4" childclass="scenery">
      <geom name="sea" type="plane" size="0 0 1" material="sea"/>
      <!-- Buoys: 1.5 m diameter, 2.4 m above the water, red/white bands of 0.4 m, a topmark. -->
      <body name="buoy_north" pos="70 0 0">
        <geom type="cylinder" size="0.75 0.2" pos="0 0 0.2" material="buoy_red"/>
        <geom type="cylinder" size="0.75 0.2" pos="0 0 0.6" material="buoy_white"/>
        <geom type="cylinder" size="0.75 0.2" pos="0 0 1.0" material="buoy_red"/>
        <geom type="cylinder" size="0.75 0.2" pos="0 0 1.4" material="buoy_white"/>
        <geom type="cylinder" size="0.6 0.2" pos="0 0 1.8" material="buoy_red"/>
        <geom type="cylinder" size="0.05 0.3" pos="0 0 2.3" rgba="0.2 0.2 0.2 1"/>
        <geom type="sphere" size="0.25" pos="0 0 2.75" rgba="0.9 0.7 0.1 1"/>
      </body>
      <body name="buoy_east" pos="1 -70 0">
        <geom type="cylinder" size="0.75 0.2" pos="0 0 0.2" material="buoy_white"/>
        <geom type="cylinder" size="0.75 0.2" pos="0 0 0.6" material="buoy_red"/>
        <geom type="cylinder" size="0.75 0.2" pos="0 0 1.0" material="buoy_white"/>
        <geom type="cylinder" size="0.75 0.2" pos="0 0 1.4" material="buoy_red"/>
        <geom type="cylinder" size="0.6 0.2" pos="0 0 1.8" material="buoy_white"/>
        <geom type="cylinder" size="0.05 0.3" pos="0 0 2.3" rgba="0.2 0.2 0.2 1"/>
        <geom type="box" size="0.25 0.25 0.25" pos="0 0 2.75" rgba="0.1 0.6 0.2 1"/>
      </body>
      <!-- Vessels: 30 m x 6 m hull with 3 m freeboard, a bridge with windows, a mast; broadside to the camera. -->
      <body name="vessel_north" pos="200 0 0">
        <geom class="hull" size="3 15 1.5" pos="0 0 1.5"/>
        <geom class="paint" size="3.05 15.05 0.15" pos="0 0 3.05"/>
        <geom class="paint" size="2.5 4 1.4" pos="0 3 4.6"/>
        <geom class="paint" size="2.2 3 0.9" pos="0 3.5 6.9"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 1.2 7.0"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 2.6 7.0"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 4.0 7.0"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 5.4 7.0"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 0.0 4.8"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 1.7 4.8"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 4.1 4.8"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 6.2 4.8"/>
        <geom class="paint" size="1.2 1.5 1.0" pos="0 -8 4.2"/>
        <geom type="cylinder" size="0.12 3" pos="0 3.5 10.8" rgba="0.3 0.3 0.3 1"/>
        <geom type="box" size="0.1 1.2 0.08" pos="0 3.5 12.5" rgba="0.3 0.3 0.3 1"/>
        <geom type="cylinder" size="0.5 1.2" pos="0 -3 4.3" rgba="0.75 0.2 0.15 1"/>
      </body>
      <body name="vessel_east" pos="0 -200 0" euler="0 0 -1.5707963">
        <geom class="hull" size="3 15 1.5" pos="0 0 1.5"/>
        <geom class="paint" size="3.05 15.05 0.15" pos="0 0 3.05"/>
        <geom class="paint" size="2.5 4 1.4" pos="0 3 4.6"/>
        <geom class="paint" size="2.2 3 0.9" pos="0 3.5 6.9"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 1.2 7.0"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 2.6 7.0"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 4.0 7.0"/>
        <geom class="window" size="0.05 0.5 0.35" pos="-2.22 5.4 7.0"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 0.0 4.8"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 1.7 4.8"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 4.1 4.8"/>
        <geom class="window" size="0.05 0.3 0.3" pos="-2.52 6.2 4.8"/>
        <geom class="paint" size="1.2 1.5 1.0" pos="0 -8 4.2"/>
        <geom type="cylinder" size="0.12 3" pos="0 3.5 10.8" rgba="0.3 0.3 0.3 1"/>
        <geom type="box" size="0.1 1.2 0.08" pos="0 3.5 12.5" rgba="0.3 0.3 0.3 1"/>
        <geom type="cylinder" size="0.5 1.2" pos="0 -3 4.3" rgba="0.15 0.35 0.7 1"/>
      </body>
    </body>
    <body name="bracket" pos="0 0 0.5">
      <geom name="bracket_plate" type="box" size="0.12 0.12 0.01" pos="0 0 0.08" rgba="0.6 0.6 0.6 1"
            contype="0" conaffinity="0"/>
      <attach model="q6155e" body="chassis" prefix="q6155e/"/>
    </body>
  </worldbody>
</mujoco>
