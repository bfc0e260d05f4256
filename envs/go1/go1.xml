<!--
  Unitree Go1, the project's own MJCF, written from ../shared/reference/go1.md (published figures
  from Unitree's robot description as carried in MuJoCo Menagerie, BSD-3-Clause).
  Primitive geoms only. Joint order FR, FL, RR, RL x (hip abduction, thigh, calf).
  Collisions: only the four foot spheres and the trunk box touch the floor (bit 1 of contype
  on the robot, bit 1 of conaffinity on the floor); the legs collide with nothing.
  Actuators: position servos = PD law at 400 Hz, tau = kp (q_des - q) - kd dq, clipped to the
  motor torque limits by forcerange. kp and kd here are placeholders: envs/go1/robot.py writes
  the gains of conf/robot/go1.yaml into the compiled model.
-->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0025" cone="pyramidal" integrator="Euler"/>
  <!-- arena per MjData: peak use is about 30 kB (trunk flat on the floor, 4 feet down); the
       default would reserve 14 MB per env -->
  <size memory="256K"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="64" height="64" rgb1="0.25 0.3 0.35" rgb2="0.35 0.4 0.45"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
    <material name="body" rgba="0.2 0.2 0.22 1"/>
    <material name="link" rgba="0.75 0.75 0.78 1"/>
    <material name="foot" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <default>
    <default class="go1">
      <joint damping="1" armature="0.01" frictionloss="0.2"/>
      <geom contype="0" conaffinity="0" group="1" material="link"/>
      <general gaintype="fixed" biastype="affine" gainprm="50" biasprm="0 -50 -1" forcelimited="true" ctrllimited="true"/>
      <site group="3" rgba="1 0 0 0.3"/>
      <default class="hip_joint">
        <joint axis="1 0 0" range="-0.863 0.863"/>
        <general forcerange="-23.7 23.7" ctrlrange="-0.863 0.863"/>
      </default>
      <default class="thigh_joint">
        <joint axis="0 1 0" range="-0.686 4.501"/>
        <general forcerange="-23.7 23.7" ctrlrange="-0.686 4.501"/>
      </default>
      <default class="calf_joint">
        <joint axis="0 1 0" range="-2.818 -0.888"/>
        <general forcerange="-35.55 35.55" ctrlrange="-2.818 -0.888"/>
      </default>
      <default class="hip_link">
        <geom type="cylinder" size="0.046 0.02" quat="0.707107 0 0.707107 0"/>
      </default>
      <default class="thigh_link">
        <geom type="capsule" size="0.0245" fromto="0 0 0 0 0 -0.213"/>
      </default>
      <default class="calf_link">
        <geom type="capsule" size="0.013" fromto="0 0 0 0 0 -0.19"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.023" pos="0 0 -0.213" contype="1" conaffinity="0" condim="3"
              friction="0.8 0.02 0.01" group="0" material="foot"/>
        <site type="sphere" size="0.026" pos="0 0 -0.213"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <!-- priority 1: a foot-floor contact takes the floor's friction, which randomization sets per env -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1"
          condim="3" priority="1" friction="0.8 0.02 0.01"/>

    <body name="trunk" pos="0 0 0.2878" childclass="go1">
      <freejoint name="root"/>
      <inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996" mass="5.204"
                diaginertia="0.0716565 0.0630105 0.0168101"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057" contype="1" conaffinity="0" condim="3"
            friction="0.8 0.02 0.01" group="0" material="body"/>
      <site name="imu" pos="0 0 0"/>
      <site name="trunk_touch" type="box" size="0.192 0.05 0.06"/>
      <camera name="track" mode="trackcom" pos="0.6 -1.6 0.6" xyaxes="0.936 0.351 0 -0.115 0.307 0.945"/>

      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FR_hip_joint" class="hip_joint"/>
        <geom class="hip_link"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FR_thigh_joint" class="thigh_joint"/>
          <geom class="thigh_link"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FR_calf_joint" class="calf_joint"/>
            <geom class="calf_link"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FL_hip_joint" class="hip_joint"/>
        <geom class="hip_link"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FL_thigh_joint" class="thigh_joint"/>
          <geom class="thigh_link"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FL_calf_joint" class="calf_joint"/>
            <geom class="calf_link"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RR_hip_joint" class="hip_joint"/>
        <geom class="hip_link"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RR_thigh_joint" class="thigh_joint"/>
          <geom class="thigh_link"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RR_calf_joint" class="calf_joint"/>
            <geom class="calf_link"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RL_hip_joint" class="hip_joint"/>
        <geom class="hip_link"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RL_thigh_joint" class="thigh_joint"/>
          <geom class="thigh_link"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RL_calf_joint" class="calf_joint"/>
            <geom class="calf_link"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="FR_hip" joint="FR_hip_joint" class="hip_joint"/>
    <general name="FR_thigh" joint="FR_thigh_joint" class="thigh_joint"/>
    <general name="FR_calf" joint="FR_calf_joint" class="calf_joint"/>
    <general name="FL_hip" joint="FL_hip_joint" class="hip_joint"/>
    <general name="FL_thigh" joint="FL_thigh_joint" class="thigh_joint"/>
    <general name="FL_calf" joint="FL_calf_joint" class="calf_joint"/>
    <general name="RR_hip" joint="RR_hip_joint" class="hip_joint"/>
    <general name="RR_thigh" joint="RR_thigh_joint" class="thigh_joint"/>
    <general name="RR_calf" joint="RR_calf_joint" class="calf_joint"/>
    <general name="RL_hip" joint="RL_hip_joint" class="hip_joint"/>
    <general name="RL_thigh" joint="RL_thigh_joint" class="thigh_joint"/>
    <general name="RL_calf" joint="RL_calf_joint" class="calf_joint"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <touch name="FR_touch" site="FR_foot"/>
    <touch name="FL_touch" site="FL_foot"/>
    <touch name="RR_touch" site="RR_foot"/>
    <touch name="RL_touch" site="RL_foot"/>
    <touch name="trunk_touch" site="trunk_touch"/>
    <actuatorfrc name="FR_hip_torque" actuator="FR_hip"/>
    <actuatorfrc name="FR_thigh_torque" actuator="FR_thigh"/>
    <actuatorfrc name="FR_calf_torque" actuator="FR_calf"/>
    <actuatorfrc name="FL_hip_torque" actuator="FL_hip"/>
    <actuatorfrc name="FL_thigh_torque" actuator="FL_thigh"/>
    <actuatorfrc name="FL_calf_torque" actuator="FL_calf"/>
    <actuatorfrc name="RR_hip_torque" actuator="RR_hip"/>
    <actuatorfrc name="RR_thigh_torque" actuator="RR_thigh"/>
    <actuatorfrc name="RR_calf_torque" actuator="RR_calf"/>
    <actuatorfrc name="RL_hip_torque" actuator="RL_hip"/>
    <actuatorfrc name="RL_thigh_torque" actuator="RL_thigh"/>
    <actuatorfrc name="RL_calf_torque" actuator="RL_calf"/>
  </sensor>

  <keyframe>
    <key name="stand" qpos="0 0 0.2878 1 0 0 0  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"
         ctrl="0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"/>
  </keyframe>
</mujoco>
