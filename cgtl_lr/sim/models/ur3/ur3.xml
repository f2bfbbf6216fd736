<!--
  Universal Robots UR3 (CB3) with a two-finger parallel gripper and a six-axis wrist
  force/torque sensor. Built from UR's published DH parameters, link masses and centres of
  mass; see README.md beside this file for where every number comes from.

  Body frames follow the standard-DH chain exactly: the body of link i is DH frame i-1 rotated
  by its joint about z, and its child sits at Tz(d_i) Tx(a_i) Rx(alpha_i). So the site `flange`
  equals DH frame 6 at every joint configuration (tests/test_kinematics.py checks this).
-->
<mujoco model="ur3">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="ur3">
      <!-- Arm links are visual only: the planner keeps them clear of the cell; the gripper
           collides. Armature stands for the reflected rotor inertia behind the harmonic drives. -->
      <geom contype="0" conaffinity="0" group="2" rgba="0.72 0.74 0.78 1"/>
      <joint axis="0 0 1" range="-6.28319 6.28319" armature="0.08" damping="0.5"/>
      <!-- One actuator default per class in MJCF, so the servo gains sit on the actuators. -->
      <default class="size3">
        <joint actuatorfrcrange="-56 56"/>
      </default>
      <default class="size1">
        <joint armature="0.02" actuatorfrcrange="-28 28"/>
      </default>
      <default class="joint_cap">
        <geom type="cylinder" rgba="0.22 0.42 0.66 1"/>
      </default>
      <default class="gripper">
        <geom contype="4" conaffinity="11" group="3" condim="4" friction="1.0 0.01 0.0005"
              solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.15 0.15 0.17 1"/>
        <default class="finger_joint">
          <joint type="slide" axis="0 1 0" range="0 0.0425" damping="200" armature="0.01" solreflimit="0.002 1"
                 actuatorgravcomp="false"/>
        </default>
        <default class="finger_pad">
          <geom type="box" size="0.011 0.002 0.022" friction="1.1 0.012 0.0005"
                rgba="0.35 0.35 0.38 1"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base_link" childclass="ur3">
      <site name="base" size="0.01" rgba="1 0 0 0.5" group="4"/>
      <inertial pos="0 0 0.03" mass="2.0" diaginertia="0.0044 0.0044 0.0036"/>
      <geom type="cylinder" size="0.064 0.043" pos="0 0 0.043"/>

      <body name="shoulder_link" gravcomp="1">
        <inertial pos="0 0 0.1319" mass="2.0" diaginertia="0.00555 0.00555 0.0036"/>
        <joint name="shoulder_pan_joint" class="size3" actuatorgravcomp="true"/>
        <geom type="cylinder" size="0.06 0.045" pos="0 0 0.1" class="joint_cap"/>
        <geom type="cylinder" size="0.054 0.06" pos="0 0 0.152" euler="1.5708 0 0"
              class="joint_cap"/>

        <body name="upper_arm_link" pos="0 0 0.1519" quat="0.70710678 0.70710678 0 0"
              gravcomp="1">
          <inertial pos="-0.11365 0 0.1157" mass="3.42" diaginertia="0.00499 0.0194 0.0194"/>
          <joint name="shoulder_lift_joint" class="size3" actuatorgravcomp="true"/>
          <geom type="capsule" fromto="-0.02 0 0.1198 -0.225 0 0.1198" size="0.045"/>
          <geom type="cylinder" size="0.05 0.055" pos="-0.24365 0 0.07" class="joint_cap"/>

          <body name="forearm_link" pos="-0.24365 0 0" gravcomp="1">
            <inertial pos="-0.16325 0 0.0238" mass="1.26" diaginertia="0.001 0.00528 0.00528"/>
            <joint name="elbow_joint" class="size3" actuatorgravcomp="true"/>
            <geom type="capsule" fromto="-0.03 0 0.0273 -0.19 0 0.0273" size="0.035"/>
            <geom type="cylinder" size="0.035 0.045" pos="-0.21325 0 0.07" class="joint_cap"/>

            <body name="wrist_1_link" pos="-0.21325 0 0" gravcomp="1">
              <inertial pos="0 -0.01 0.11235" mass="0.8" diaginertia="0.00088 0.00088 0.00049"/>
              <joint name="wrist_1_joint" class="size1" actuatorgravcomp="true"/>
              <geom type="cylinder" size="0.032 0.04" pos="0 0 0.11235" euler="1.5708 0 0"
                    class="joint_cap"/>

              <body name="wrist_2_link" pos="0 0 0.11235" quat="0.70710678 0.70710678 0 0"
                    gravcomp="1">
                <inertial pos="0 0.01 0.08535" mass="0.8" diaginertia="0.00088 0.00088 0.00049"/>
                <joint name="wrist_2_joint" class="size1" actuatorgravcomp="true"/>
                <geom type="cylinder" size="0.032 0.04" pos="0 0 0.08535" euler="1.5708 0 0"
                      class="joint_cap"/>

                <body name="wrist_3_link" pos="0 0 0.08535" quat="0.70710678 -0.70710678 0 0"
                      gravcomp="1">
                  <inertial pos="0 0 0.0619" mass="0.35" diaginertia="0.000136 0.000136 0.00018"/>
                  <joint name="wrist_3_joint" class="size1" actuatorgravcomp="true"/>
                  <geom type="cylinder" size="0.032 0.01" pos="0 0 0.0719"/>
                  <site name="flange" pos="0 0 0.0819" size="0.006" rgba="0 1 0 0.5" group="4"/>

                  <!-- Wrist F/T sensor (Robotiq FT 300 class): its robot-side half rides on
                       the flange; the tool-side half and everything beyond is the child body
                       whose interaction force the sensors report. Gravity compensation stops
                       at the sensor, so it weighs the gripper and the payload as a real one does. -->
                  <body name="ft_sensor_link" pos="0 0 0.0819" gravcomp="1">
                    <inertial pos="0 0 0.009" mass="0.15" diaginertia="5e-5 5e-5 9e-5"/>
                    <geom type="cylinder" size="0.0375 0.009" pos="0 0 0.009"
                          rgba="0.25 0.25 0.28 1"/>

                    <body name="gripper_base" pos="0 0 0.0375">
                      <site name="ft_site" size="0.005" rgba="1 1 0 0.5" group="4"/>
                      <inertial pos="0 0 0.045" mass="0.75" diaginertia="0.0009 0.0008 0.0005"/>
                      <geom type="cylinder" size="0.0375 0.0095" pos="0 0 -0.0095"
                            rgba="0.25 0.25 0.28 1"/>
                      <geom class="gripper" type="box" size="0.045 0.03 0.035" pos="0 0 0.035"/>
                      <site name="tcp" pos="0 0 0.130" size="0.004" rgba="0 0 1 0.5" group="4"/>

                      <body name="left_finger" pos="0 0 0.07">
                        <inertial pos="0 0.006 0.035" mass="0.045" diaginertia="1.8e-5 1.8e-5 4e-6"/>
                        <joint name="left_finger_joint" class="finger_joint"/>
                        <geom class="gripper" type="box" size="0.011 0.004 0.035" pos="0 0.006 0.035"/>
                        <geom name="left_pad" class="finger_pad" pos="0 0.002 0.048"/>
                      </body>
                      <body name="right_finger" pos="0 0 0.07">
                        <inertial pos="0 -0.006 0.035" mass="0.045" diaginertia="1.8e-5 1.8e-5 4e-6"/>
                        <joint name="right_finger_joint" class="finger_joint" axis="0 -1 0"/>
                        <geom class="gripper" type="box" size="0.011 0.004 0.035" pos="0 -0.006 0.035"/>
                        <geom name="right_pad" class="finger_pad" pos="0 -0.002 0.048"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- Sum of both finger strokes: one force-controlled drive closes the two fingers. -->
    <fixed name="finger_stroke">
      <joint joint="left_finger_joint" coef="1"/>
      <joint joint="right_finger_joint" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <!-- Rack-and-pinion symmetry of a parallel gripper: both fingers move together. -->
    <joint joint1="right_finger_joint" joint2="left_finger_joint" polycoef="0 1 0 0 0"
           solref="0.005 1"/>
  </equality>

  <actuator>
    <!-- A UR controller tracks a joint trajectory: position servo plus velocity feed-forward. -->
    <position name="shoulder_pan" joint="shoulder_pan_joint" kp="4000" ctrlrange="-6.28319 6.28319"/>
    <position name="shoulder_lift" joint="shoulder_lift_joint" kp="4000" ctrlrange="-6.28319 6.28319"/>
    <position name="elbow" joint="elbow_joint" kp="4000" ctrlrange="-6.28319 6.28319"/>
    <position name="wrist_1" joint="wrist_1_joint" kp="800" ctrlrange="-6.28319 6.28319"/>
    <position name="wrist_2" joint="wrist_2_joint" kp="800" ctrlrange="-6.28319 6.28319"/>
    <position name="wrist_3" joint="wrist_3_joint" kp="800" ctrlrange="-6.28319 6.28319"/>
    <velocity name="shoulder_pan_velocity" joint="shoulder_pan_joint" kv="160" ctrlrange="-3.14159 3.14159"/>
    <velocity name="shoulder_lift_velocity" joint="shoulder_lift_joint" kv="160" ctrlrange="-3.14159 3.14159"/>
    <velocity name="elbow_velocity" joint="elbow_joint" kv="160" ctrlrange="-3.14159 3.14159"/>
    <velocity name="wrist_1_velocity" joint="wrist_1_joint" kv="24" ctrlrange="-6.28319 6.28319"/>
    <velocity name="wrist_2_velocity" joint="wrist_2_joint" kv="24" ctrlrange="-6.28319 6.28319"/>
    <velocity name="wrist_3_velocity" joint="wrist_3_joint" kv="24" ctrlrange="-6.28319 6.28319"/>
    <!-- Force-controlled finger drive: ctrl -1 closes with `gear` newtons per finger, +1 opens;
         the finger damping sets the stroke speed (~0.1 m/s), as on a Robotiq 2F gripper. -->
    <motor name="gripper" tendon="finger_stroke" ctrlrange="-1 1" gear="30"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
    <jointpos name="left_finger_pos" joint="left_finger_joint"/>
  </sensor>
</mujoco>
