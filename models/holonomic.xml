<!-- mrpp-mj holonomic disc robot: driven in x, y and yaw by force/torque actuators.
     Standalone MJCF; mrpp-mj attaches it with a prefix ("r1/") and resizes it
     to each robot's radius (mass and force limits scale with the disc area).
     See holonomic.README.md. -->
<mujoco model="holonomic">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>

  <custom>
    <!-- metadata read by mrpp-mj (not by MuJoCo) -->
    <numeric name="mrpp_nominal_radius" data="0.25"/>
    <!-- smallest radius it is built at (paper-s1 tracks within 0.3 mm from 0.01 m to
         0.5 m; MuJoCo refuses a body as light as 1e-12 m of radius makes it) -->
    <numeric name="mrpp_min_radius" data="0.01"/>
    <!-- its drive per unit of mass, the same at every size: force limit / mass (40 N /
         10.01 kg, rounded down) and x, y damping / mass (10 N s/m / 10.01 kg, rounded up).
         When a scenario is loaded, mrpp-mj checks that no move of a robot ever needs more
         than drive_acceleration: its acceleration plus drive_loss x its speed -->
    <numeric name="mrpp_drive_acceleration" data="3.99"/>
    <numeric name="mrpp_drive_loss" data="1.0"/>
  </custom>

  <default>
    <default class="robot">
      <!-- contact bits: 1 floor, 2 static world (obstacles, walls), 4 robot bodies.
           The chassis touches static geometry and other robots, never the floor:
           the slide joints carry it. -->
      <geom contype="4" conaffinity="6" condim="3" friction="0.6 0.005 0.0001"/>
      <!-- rolling and drive-train losses: unpowered, it coasts to rest in about 1 s -->
      <joint armature="0.0" damping="10"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" mass="0" group="2"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.1" childclass="robot">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1" damping="0.3"/>
      <!-- 0.25 m disc, 0.15 m tall, 10 kg -->
      <geom name="chassis" type="cylinder" size="0.25 0.075" density="340" rgba="0.2 0.45 0.8 1"/>
      <geom name="heading" class="visual" type="box" size="0.09 0.02 0.005" pos="0.12 0 0.078"
            rgba="1 1 1 1"/>
      <site name="center" pos="0 0 0" size="0.01"/>
    </body>
  </worldbody>

  <actuator>
    <!-- 4 m/s^2 of authority for the nominal 10 kg disc -->
    <motor name="fx" joint="x" ctrlrange="-40 40"/>
    <motor name="fy" joint="y" ctrlrange="-40 40"/>
    <motor name="tz" joint="yaw" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
