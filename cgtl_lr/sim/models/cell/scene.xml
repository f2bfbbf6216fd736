<!--
  The grasp-and-throw cell: a table, lights, the UR3 (included), and the default classes that
  cgtl_lr.sim.cell uses when it adds the workspace bin, the eight-compartment box, the two
  cameras and the objects of a scene config.
-->
<mujoco model="cgtl_cell">
  <include file="../ur3/ur3.xml"/>

  <compiler angle="radian" autolimits="true"/>
  <!-- implicitfast integrates the servo damping implicitly; elliptic cones hold grasps well.
       Sleeping lets objects at rest in the bin drop out of the computation until touched. -->
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="5">
    <flag sleep="enable"/>
  </option>
  <statistic center="0.2 0.35 0.2" extent="1.2" meansize="0.05"/>

  <visual>
    <!-- No shadows or multisampling: software GL renders a 224 x 224 frame in a few ms. -->
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="640" offheight="480" azimuth="-130" elevation="-25"/>
    <map znear="0.02" zfar="4"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0.05 0.05 0.05"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.8" rgb2="0.76 0.76 0.74"
             width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="8 8" reflectance="0"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.78 0.84 0.9" rgb2="0.35 0.4 0.46"
             width="256" height="256"/>
  </asset>

  <default>
    <default class="environment">
      <geom contype="1" conaffinity="0" group="1" friction="0.6 0.005 0.0001" condim="3"
            solref="0.004 1"/>
      <default class="bin_wall">
        <geom type="box" rgba="0.55 0.42 0.30 1"/>
      </default>
      <default class="box_wall">
        <geom type="box" rgba="0.30 0.45 0.60 1"/>
      </default>
    </default>
    <!-- Contact bits: 1 fixed environment, 2 objects, 4 gripper, 8 workbench top as a plane,
         16 workbench as a box. A plane is infinite, so only objects on the bench (the bin's
         contents) collide with it: plane contacts are analytic and far cheaper than
         box-cylinder ones. An object thrown or fallen off the bench switches to the box
         (cgtl_lr.sim.dynamics.CellDynamics.leave_bench); the surfaces are the same. -->
    <default class="object">
      <!-- condim 3 between objects; a pair takes the larger condim, so the finger pads still
           add torsional friction (condim 4) to every grasp. -->
      <geom contype="2" conaffinity="15" group="0" condim="3" solref="0.004 1"
            solimp="0.95 0.99 0.001"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.3 0.3 2.0" dir="0 0 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <!-- The robot's workbench (top at z = 0, the UR3 base and the bin stand on it); the storage
         box stands on the floor 0.30 m lower, outside the bench and the arm's reach. -->
    <geom name="floor" type="plane" size="3 3 0.02" pos="0 0 -0.30" material="table"
          class="environment"/>
    <geom name="workbench" type="box" size="0.475 0.45 0.15" pos="0.125 0 -0.15"
          rgba="0.62 0.6 0.56 1" class="environment" contype="16"/>
    <geom name="workbench_top" type="plane" size="0.475 0.45 0.01" pos="0.125 0 0"
          class="environment" contype="8" rgba="0 0 0 0"/>
  </worldbody>
</mujoco>
