<!-- mrpp-mj differential-drive robot: two velocity-servoed wheels and two
     frictionless casters; it moves by wheel-floor friction (free joint).
     Standalone MJCF; mrpp-mj attaches it with a prefix ("r1/") and resizes it
     to each robot's radius. See diff_drive.README.md. -->
<mujoco model="diff_drive">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>

  <custom>
    <!-- metadata read by mrpp-mj (not by MuJoCo) -->
    <numeric name="mrpp_nominal_radius" data="0.25"/>
    <numeric name="mrpp_wheel_radius" data="0.05"/>
    <!-- wheel-centre offset from the axis, as a fraction of the chassis radius -->
    <numeric name="mrpp_track_fraction" data="0.8"/>
    <numeric name="mrpp_max_wheel_speed" data="30"/>
    <!-- in-place turn limits used by the planner's timing (model defaults) -->
    <numeric name="mrpp_max_yaw_rate" data="1.5"/>
    <numeric name="mrpp_max_yaw_acceleration" data="3.0"/>
    <numeric name="mrpp_max_yaw_jerk" data="15.0"/>
    <!-- longest physics step it is driven with: at 0.0035 s and above the wheels lose
         traction (0.31 m off the reference; see diff_drive.README.md) -->
    <numeric name="mrpp_max_timestep" data="0.003"/>
    <!-- smallest chassis radius it is built at: its wheels keep their 0.05 m radius, and
         on paper-s1 it tracks within 0.024 m at 0.12 m, 0.068 m at 0.11 m, 0.21 m at
         0.10 m and loses its plan at 0.08 m (0.012 m at the nominal 0.25 m) -->
    <numeric name="mrpp_min_radius" data="0.12"/>
  </custom>

  <default>
    <default class="robot">
      <!-- contact bits: 1 floor, 2 static world (obstacles, walls), 4 robot bodies -->
      <geom contype="4" conaffinity="6" condim="3" friction="0.6 0.005 0.0001"/>
    </default>
    <default class="wheel">
      <!-- wheels and casters touch only the floor -->
      <geom contype="0" conaffinity="1" condim="3" friction="1.2 0.01 0.0001"
            solref="0.004 1" rgba="0.1 0.1 0.1 1"/>
      <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.0005"/>
    </default>
    <default class="caster">
      <geom type="sphere" size="0.025" contype="0" conaffinity="1" condim="1"
            solref="0.004 1" rgba="0.5 0.5 0.5 1" mass="0.1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" mass="0" group="2"/>
    </default>
  </default>

  <worldbody>
    <!-- body origin on the wheel axis, 0.05 m (the wheel radius) above the floor -->
    <body name="base" pos="0 0 0.05" childclass="robot">
      <freejoint name="root"/>
      <!-- 0.25 m disc chassis, 7 kg, and a 2 kg battery behind the axle: the robot rests
           on its wheels and the back caster (which carries about a tenth of the weight);
           the front caster sits 3 mm above the floor and only stops it tipping forward -->
      <geom name="chassis" type="cylinder" size="0.25 0.06" pos="0 0 0.07" mass="7"
            rgba="0.85 0.45 0.15 1"/>
      <geom name="battery" class="visual" type="box" size="0.04 0.08 0.03" pos="-0.15 0 0.04"
            mass="2" rgba="0.2 0.2 0.2 1"/>
      <geom name="heading" class="visual" type="box" size="0.09 0.02 0.005" pos="0.12 0 0.133"
            rgba="1 1 1 1"/>
      <geom name="caster_front" class="caster" pos="0.175 0 -0.022"/>
      <geom name="caster_back" class="caster" pos="-0.175 0 -0.025"/>
      <site name="center" pos="0 0 0" size="0.01"/>
      <body name="left_wheel" pos="0 0.2 0">
        <joint name="left" class="wheel"/>
        <geom name="left_tyre" class="wheel" type="sphere" size="0.05" mass="0.4"/>
        <geom name="left_rim" class="visual" type="cylinder" size="0.05 0.015" zaxis="0 1 0"
              rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="right_wheel" pos="0 -0.2 0">
        <joint name="right" class="wheel"/>
        <geom name="right_tyre" class="wheel" type="sphere" size="0.05" mass="0.4"/>
        <geom name="right_rim" class="visual" type="cylinder" size="0.05 0.015" zaxis="0 1 0"
              rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- wheel speed servos: torque = kv (ctrl - speed), limited to 3 N m -->
    <velocity name="left" joint="left" kv="3" ctrlrange="-30 30" forcerange="-3 3"/>
    <velocity name="right" joint="right" kv="3" ctrlrange="-30 30" forcerange="-3 3"/>
  </actuator>
</mujoco>
