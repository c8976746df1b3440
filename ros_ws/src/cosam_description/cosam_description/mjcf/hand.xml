<!--
  CoSAM2 three-fingered hand (stand-in for the HKUST hand of the paper's section 5).

  Hand only: Pinocchio's buildModelFromMJCF keeps only the first top-level body tree, so the ball
  and the environment live in scene*.xml, which include this file.

  Frames (REP 103, SI units, radians): the world frame is the palm frame; the palm plane is z = 0,
  z up, fingers point up. Finger i's base sits on a 100 mm circle at longitude 170, -70, 50 deg
  (i = 1, 2, 3), the final contact longitudes of section 5. Each finger has four revolute joints:
    finger{i}_abduction  about the vertical axis of the base post (positive counter-clockwise);
    finger{i}_proximal   flexion about -y of the post frame at the top of the 30 mm post; the
                         70 mm proximal link points radially outward at zero;
    finger{i}_distal     flexion about -y at the end of the proximal link; the 140 mm distal link
                         points up at zero; positive flexion tips both links inward/up;
    finger{i}_spin       about the z axis of the tip frame, which passes through the centre of the
                         10 mm tip hemisphere: spinning never moves the tip surface's centre, so it
                         only sets how the tip rolls on the ball.
  Sites: finger{i}_tip at the tip-hemisphere centre (z along the spin axis, out of the finger; x at
  zero spin horizontal and pointing inward, towards the palm axis, when the distal link leans
  1.1 rad inward); finger{i}_tactile (slightly larger sphere) carries the touch sensor.
  Geoms: *_visual (class visual, no collision) and *_collision (class collision); the fingertip's
  contact surface is the sphere finger{i}_tip_collision (the hemispherical top of the finger).
  No gravcomp: the links have their real weight in MuJoCo, and g_ext of eq. (1) is Pinocchio's
  gravity torque on the links (cosam_core.hand_model.gravity_torques).
  Joint velocity limits (not an MJCF joint attribute) are the custom numerics
  finger{i}_<joint>_velocity_limit [rad/s].
  The equalities finger{i}_spin_lock (inactive by default) lock the spin joints when activated
  (stiff: solref 2 ms, impedance 0.999, so they hold even against a saturated spin servo);
  the simulator sets polycoef[0] (model.eq_data[k, 0]) to the spin angle to hold [rad] and
  data.eq_active[k] = 1 (no separate locked scene).
-->
<mujoco model="cosam_hand">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10"
    noslip_iterations="5"/>

  <default>
    <default class="cosam_hand">
      <joint type="hinge" damping="0.01" armature="0.0001" actuatorfrcrange="-1 1"/>
      <position kp="10" kv="0.15" forcerange="-1 1" inheritrange="1"/>
      <geom condim="3" friction="0.9 0.005 0.0001" solref="0.005 1" solimp="0.95 0.99 0.001"/>
      <default class="abduction">
        <joint axis="0 0 1" range="-1.6 1.6"/>
      </default>
      <default class="proximal">
        <joint axis="0 -1 0" range="-0.35 1.65"/>
      </default>
      <default class="distal">
        <joint axis="0 -1 0" range="-0.8 1.6"/>
      </default>
      <default class="spin">
        <joint axis="0 0 1" range="-6.2832 6.2832" damping="0.001" armature="1e-05"
          actuatorfrcrange="-0.3 0.3"/>
        <position kp="2" kv="0.02" forcerange="-0.3 0.3"/>
      </default>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0"
          material="finger"/>
        <default class="tip_visual">
          <geom type="sphere" size="0.01" material="tip"/>
        </default>
        <default class="tip_marker">
          <!-- A stripe along tip x, so that the spin is visible. -->
          <geom type="box" size="0.0075 0.0015 0.0015" pos="0.0035 0 0" material="marker"/>
        </default>
      </default>
      <default class="collision">
        <geom type="capsule" group="3"/>
        <default class="tip_collision">
          <geom type="sphere" size="0.01"/>
        </default>
      </default>
      <default class="tip">
        <site type="sphere" size="0.002" group="4" rgba="1 0 0 1"/>
      </default>
      <default class="tactile">
        <site type="sphere" size="0.0115" group="5" rgba="0 1 0 0.2"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="palm" rgba="0.35 0.35 0.4 1"/>
    <material name="finger" rgba="0.75 0.75 0.8 1"/>
    <material name="tip" rgba="0.2 0.2 0.25 1"/>
    <material name="marker" rgba="0.9 0.5 0.1 1"/>
  </asset>

  <worldbody>
    <!-- The palm is fixed to the world (no joint); its top face is the plane z = 0. -->
    <body name="palm" childclass="cosam_hand">
      <inertial pos="0 0 -0.005" mass="0.5" diaginertia="0.002 0.002 0.004"/>
      <geom name="palm_visual" class="visual" type="cylinder" size="0.125 0.005" pos="0 0 -0.005"
        material="palm"/>
      <geom name="palm_collision" class="collision" type="cylinder" size="0.125 0.005"
        pos="0 0 -0.005"/>
      <!-- Finger 1: base at longitude 170 deg on the 100 mm circle; post frame x points
           radially outward, y along the circle (counter-clockwise), z up. -->
      <body name="finger1_post_link" pos="-0.098480775 0.017364818 0"
        quat="0.087155743 0 0 0.996194698">
        <inertial pos="0 0 0.015" mass="0.02" diaginertia="2e-06 2e-06 8e-07"/>
        <joint name="finger1_abduction" class="abduction"/>
        <geom name="finger1_post_visual" class="visual" fromto="0 0 0 0 0 0.03" size="0.009"/>
        <geom name="finger1_post_collision" class="collision" fromto="0 0 0 0 0 0.03"
          size="0.009"/>
        <body name="finger1_proximal_link" pos="0 0 0.03">
          <inertial pos="0.035 0 0" mass="0.03" diaginertia="1e-06 1.3e-05 1.3e-05"/>
          <joint name="finger1_proximal" class="proximal"/>
          <geom name="finger1_proximal_visual" class="visual" fromto="0 0 0 0.07 0 0"
            size="0.008"/>
          <geom name="finger1_proximal_collision" class="collision" fromto="0 0 0 0.07 0 0"
            size="0.008"/>
          <body name="finger1_distal_link" pos="0.07 0 0">
            <inertial pos="0 0 0.066" mass="0.04" diaginertia="6e-05 6e-05 1e-06"/>
            <joint name="finger1_distal" class="distal"/>
            <geom name="finger1_distal_visual" class="visual" fromto="0 0 0 0 0 0.132"
              size="0.0065"/>
            <geom name="finger1_distal_collision" class="collision" fromto="0 0 0 0 0 0.132"
              size="0.0065"/>
            <!-- Fingertip: origin at the centre of the tip hemisphere, z along the spin axis
                 (tilted 1.1 rad from the distal link so that it is vertical when the link
                 leans 1.1 rad inward), x horizontal pointing inward at that pitch. -->
            <body name="finger1_tip_link" pos="0 0 0.14" xyaxes="-0.453596121 0 0.89120736 0 -1 0">
              <inertial pos="0 0 0" mass="0.01" diaginertia="4e-07 4e-07 4e-07"/>
              <joint name="finger1_spin" class="spin"/>
              <geom name="finger1_tip_visual" class="tip_visual"/>
              <geom name="finger1_tip_marker" class="tip_marker"/>
              <geom name="finger1_tip_collision" class="tip_collision"/>
              <site name="finger1_tip" class="tip"/>
              <site name="finger1_tactile" class="tactile"/>
            </body>
          </body>
        </body>
      </body>
      <!-- Finger 2: base at longitude -70 deg on the 100 mm circle; post frame x points
           radially outward, y along the circle (counter-clockwise), z up. -->
      <body name="finger2_post_link" pos="0.034202014 -0.093969262 0"
        quat="0.819152044 0 0 -0.573576436">
        <inertial pos="0 0 0.015" mass="0.02" diaginertia="2e-06 2e-06 8e-07"/>
        <joint name="finger2_abduction" class="abduction"/>
        <geom name="finger2_post_visual" class="visual" fromto="0 0 0 0 0 0.03" size="0.009"/>
        <geom name="finger2_post_collision" class="collision" fromto="0 0 0 0 0 0.03"
          size="0.009"/>
        <body name="finger2_proximal_link" pos="0 0 0.03">
          <inertial pos="0.035 0 0" mass="0.03" diaginertia="1e-06 1.3e-05 1.3e-05"/>
          <joint name="finger2_proximal" class="proximal"/>
          <geom name="finger2_proximal_visual" class="visual" fromto="0 0 0 0.07 0 0"
            size="0.008"/>
          <geom name="finger2_proximal_collision" class="collision" fromto="0 0 0 0.07 0 0"
            size="0.008"/>
          <body name="finger2_distal_link" pos="0.07 0 0">
            <inertial pos="0 0 0.066" mass="0.04" diaginertia="6e-05 6e-05 1e-06"/>
            <joint name="finger2_distal" class="distal"/>
            <geom name="finger2_distal_visual" class="visual" fromto="0 0 0 0 0 0.132"
              size="0.0065"/>
            <geom name="finger2_distal_collision" class="collision" fromto="0 0 0 0 0 0.132"
              size="0.0065"/>
            <!-- Fingertip: origin at the centre of the tip hemisphere, z along the spin axis
                 (tilted 1.1 rad from the distal link so that it is vertical when the link
                 leans 1.1 rad inward), x horizontal pointing inward at that pitch. -->
            <body name="finger2_tip_link" pos="0 0 0.14" xyaxes="-0.453596121 0 0.89120736 0 -1 0">
              <inertial pos="0 0 0" mass="0.01" diaginertia="4e-07 4e-07 4e-07"/>
              <joint name="finger2_spin" class="spin"/>
              <geom name="finger2_tip_visual" class="tip_visual"/>
              <geom name="finger2_tip_marker" class="tip_marker"/>
              <geom name="finger2_tip_collision" class="tip_collision"/>
              <site name="finger2_tip" class="tip"/>
              <site name="finger2_tactile" class="tactile"/>
            </body>
          </body>
        </body>
      </body>
      <!-- Finger 3: base at longitude 50 deg on the 100 mm circle; post frame x points
           radially outward, y along the circle (counter-clockwise), z up. -->
      <body name="finger3_post_link" pos="0.064278761 0.076604444 0"
        quat="0.906307787 0 0 0.422618262">
        <inertial pos="0 0 0.015" mass="0.02" diaginertia="2e-06 2e-06 8e-07"/>
        <joint name="finger3_abduction" class="abduction"/>
        <geom name="finger3_post_visual" class="visual" fromto="0 0 0 0 0 0.03" size="0.009"/>
        <geom name="finger3_post_collision" class="collision" fromto="0 0 0 0 0 0.03"
          size="0.009"/>
        <body name="finger3_proximal_link" pos="0 0 0.03">
          <inertial pos="0.035 0 0" mass="0.03" diaginertia="1e-06 1.3e-05 1.3e-05"/>
          <joint name="finger3_proximal" class="proximal"/>
          <geom name="finger3_proximal_visual" class="visual" fromto="0 0 0 0.07 0 0"
            size="0.008"/>
          <geom name="finger3_proximal_collision" class="collision" fromto="0 0 0 0.07 0 0"
            size="0.008"/>
          <body name="finger3_distal_link" pos="0.07 0 0">
            <inertial pos="0 0 0.066" mass="0.04" diaginertia="6e-05 6e-05 1e-06"/>
            <joint name="finger3_distal" class="distal"/>
            <geom name="finger3_distal_visual" class="visual" fromto="0 0 0 0 0 0.132"
              size="0.0065"/>
            <geom name="finger3_distal_collision" class="collision" fromto="0 0 0 0 0 0.132"
              size="0.0065"/>
            <!-- Fingertip: origin at the centre of the tip hemisphere, z along the spin axis
                 (tilted 1.1 rad from the distal link so that it is vertical when the link
                 leans 1.1 rad inward), x horizontal pointing inward at that pitch. -->
            <body name="finger3_tip_link" pos="0 0 0.14" xyaxes="-0.453596121 0 0.89120736 0 -1 0">
              <inertial pos="0 0 0" mass="0.01" diaginertia="4e-07 4e-07 4e-07"/>
              <joint name="finger3_spin" class="spin"/>
              <geom name="finger3_tip_visual" class="tip_visual"/>
              <geom name="finger3_tip_marker" class="tip_marker"/>
              <geom name="finger3_tip_collision" class="tip_collision"/>
              <site name="finger3_tip" class="tip"/>
              <site name="finger3_tactile" class="tactile"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The palm is welded to the world, so its contacts with the first links are not filtered
         as parent-child pairs. -->
    <exclude body1="palm" body2="finger1_post_link"/>
    <exclude body1="palm" body2="finger1_proximal_link"/>
    <exclude body1="palm" body2="finger2_post_link"/>
    <exclude body1="palm" body2="finger2_proximal_link"/>
    <exclude body1="palm" body2="finger3_post_link"/>
    <exclude body1="palm" body2="finger3_proximal_link"/>
  </contact>

  <equality>
    <joint name="finger1_spin_lock" joint1="finger1_spin" polycoef="0 0 0 0 0"
      active="false" solref="0.002 1" solimp="0.999 0.9999 0.001"/>
    <joint name="finger2_spin_lock" joint1="finger2_spin" polycoef="0 0 0 0 0"
      active="false" solref="0.002 1" solimp="0.999 0.9999 0.001"/>
    <joint name="finger3_spin_lock" joint1="finger3_spin" polycoef="0 0 0 0 0"
      active="false" solref="0.002 1" solimp="0.999 0.9999 0.001"/>
  </equality>

  <actuator>
    <position name="finger1_abduction" joint="finger1_abduction" class="abduction"/>
    <position name="finger1_proximal" joint="finger1_proximal" class="proximal"/>
    <position name="finger1_distal" joint="finger1_distal" class="distal"/>
    <position name="finger1_spin" joint="finger1_spin" class="spin"/>
    <position name="finger2_abduction" joint="finger2_abduction" class="abduction"/>
    <position name="finger2_proximal" joint="finger2_proximal" class="proximal"/>
    <position name="finger2_distal" joint="finger2_distal" class="distal"/>
    <position name="finger2_spin" joint="finger2_spin" class="spin"/>
    <position name="finger3_abduction" joint="finger3_abduction" class="abduction"/>
    <position name="finger3_proximal" joint="finger3_proximal" class="proximal"/>
    <position name="finger3_distal" joint="finger3_distal" class="distal"/>
    <position name="finger3_spin" joint="finger3_spin" class="spin"/>
  </actuator>

  <sensor>
    <touch name="finger1_touch" site="finger1_tactile"/>
    <touch name="finger2_touch" site="finger2_tactile"/>
    <touch name="finger3_touch" site="finger3_tactile"/>
  </sensor>

  <custom>
    <numeric name="finger1_abduction_velocity_limit" data="3"/>
    <numeric name="finger1_proximal_velocity_limit" data="3"/>
    <numeric name="finger1_distal_velocity_limit" data="3"/>
    <numeric name="finger1_spin_velocity_limit" data="10"/>
    <numeric name="finger2_abduction_velocity_limit" data="3"/>
    <numeric name="finger2_proximal_velocity_limit" data="3"/>
    <numeric name="finger2_distal_velocity_limit" data="3"/>
    <numeric name="finger2_spin_velocity_limit" data="10"/>
    <numeric name="finger3_abduction_velocity_limit" data="3"/>
    <numeric name="finger3_proximal_velocity_limit" data="3"/>
    <numeric name="finger3_distal_velocity_limit" data="3"/>
    <numeric name="finger3_spin_velocity_limit" data="10"/>
  </custom>
</mujoco>
