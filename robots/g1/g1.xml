<!--
  ghost_jax G1: Unitree G1 humanoid, 29 actuated DoF, mesh-free and ready for MJX.

  Kinematic and inertial numbers (body frames, inertials, joint axes and ranges, rotor armature,
  torque limits) are those of MuJoCo Menagerie's unitree_g1 model (BSD-3-Clause); the structure,
  the primitive geometry, the gains and the collision set are this project's. See README.md.

  Layout:
    defaults   one joint/actuator class per motor type (armature, torque limit, PD gains),
               one geom class each for visual, collision and foot-contact geometry
    worldbody  pelvis (free base) -> legs, waist -> torso -> arms
    contact    self-collision pairs only; floor pairs live in scene.xml
-->
<mujoco model="ghost_jax_g1_29dof">
  <compiler angle="radian" autolimits="true"/>

  <!-- 200 Hz physics; the policy runs at 50 Hz (4 substeps). Small Newton budget for MJX. -->
  <option timestep="0.005" integrator="implicitfast" solver="Newton" iterations="4"
    ls_iterations="8" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <asset>
    <material name="shell" rgba="0.78 0.79 0.82 1"/>
    <material name="joint" rgba="0.18 0.19 0.22 1"/>
    <material name="accent" rgba="0.15 0.45 0.75 1"/>
    <material name="sole" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <default>
    <default class="g1">
      <!-- Every geom is massless (explicit <inertial> everywhere) and collides only through <pair>. -->
      <geom contype="0" conaffinity="0" density="0" condim="1"/>
      <site group="5" size="0.01" rgba="0.9 0.1 0.1 1"/>
      <joint frictionloss="0.1" solreflimit="0.01 1" solimplimit="0 0.99 0.01"/>
      <position inheritrange="1"/>

      <default class="vis">
        <geom group="2" type="capsule" material="shell"/>
        <default class="vis_joint">
          <geom type="cylinder" material="joint"/>
        </default>
      </default>
      <default class="col">
        <geom group="3" type="capsule" rgba="0.2 0.7 0.3 0.35"/>
        <!-- Floor contact points: 4 small spheres per foot, bottoms flush at z = -0.037 in the
             ankle-roll frame (the sole plane; also where the foot sites sit). -->
        <default class="sole_point">
          <geom type="sphere" size="0.008" rgba="0.9 0.5 0.1 0.8"/>
        </default>
      </default>

      <!-- Motor classes. armature = reflected rotor inertia (kg m^2); PD gains are
           kp = armature (2 pi 10 Hz)^2, kv = 2 * 2.0 * armature (2 pi 10 Hz). -->
      <default class="m7520_14">
        <joint armature="0.01017752004" actuatorfrcrange="-88 88"/>
        <position kp="40.17923863158366" kv="2.557889775154152"/>
      </default>
      <default class="m7520_22">
        <joint armature="0.025101925" actuatorfrcrange="-139 139"/>
        <position kp="99.098427782326" kv="6.3088018536769574"/>
      </default>
      <default class="m5020_dual">
        <joint armature="0.00721945" actuatorfrcrange="-50 50"/>
        <position kp="28.501246197377824" kv="1.8144456866367065"/>
      </default>
      <default class="m5020">
        <joint armature="0.003609725" actuatorfrcrange="-25 25"/>
        <position kp="14.250623098688912" kv="0.9072228433183532"/>
      </default>
      <default class="m4010">
        <joint armature="0.00425" actuatorfrcrange="-5 5"/>
        <position kp="16.77832748185191" kv="1.0681415022205298"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.79" childclass="g1">
      <freejoint name="floating_base_joint"/>
      <inertial mass="3.813" pos="0 0 -0.07605" quat="1 0 -0.000399148 0"
        diaginertia="0.010549 0.0093089 0.0079184"/>
      <camera name="track" mode="trackcom" pos="2.2 -2.2 0.25" xyaxes="0.7071 0.7071 0 -0.0141 0.0141 0.9998"/>
      <site name="imu_in_pelvis" pos="0.04525 0 -0.08339"/>
      <geom class="vis" type="box" size="0.05 0.085 0.045" pos="0 0 -0.085"/>
      <geom class="vis_joint" size="0.045 0.015" pos="0 0 -0.03"/>
      <geom name="pelvis_collision" class="col" type="sphere" size="0.07" pos="0 0 -0.08"/>

      <!-- ============================== left leg ============================== -->
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial mass="1.35" pos="0.002741 0.047791 -0.02606" quat="0.954862 0.293964 0.0302556 0.030122"
          diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="left_hip_pitch_joint" class="m7520_14" axis="0 1 0" range="-2.5307 2.8798"/>
        <geom class="vis_joint" size="0.045 0.03" pos="0 0.03 0" zaxis="0 1 0"/>
        <geom class="vis" size="0.03" fromto="0 0.045 -0.005 0 0.052 -0.03"/>
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial mass="1.52" pos="0.029812 -0.001045 -0.087934" quat="0.977808 -1.97119e-05 0.205576 -0.0403793"
            diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="left_hip_roll_joint" class="m7520_22" axis="1 0 0" range="-0.5236 2.9671"/>
          <geom class="vis_joint" size="0.045 0.03" pos="0 0 0" zaxis="1 0 0"/>
          <geom class="vis" size="0.05" fromto="0.025 0 -0.02 0.025 0 -0.09"/>
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial mass="1.702" pos="-0.057709 -0.010981 -0.15078" quat="0.600598 0.15832 0.223482 0.751181"
              diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="left_hip_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom class="vis" size="0.055" fromto="-0.005 0 -0.03 -0.065 0 -0.16" material="accent"/>
            <geom name="left_thigh_collision" class="col" size="0.055" fromto="0 0 -0.03 -0.06 0 -0.17"/>
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial mass="1.932" pos="0.005457 0.003964 -0.12074" quat="0.923418 -0.0327699 0.0158246 0.382067"
                diaginertia="0.0113804 0.0112778 0.00146458"/>
              <joint name="left_knee_joint" class="m7520_22" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom class="vis_joint" size="0.04 0.035" zaxis="0 1 0"/>
              <geom class="vis" size="0.042" fromto="0.01 0 -0.03 0.008 0 -0.15"/>
              <geom class="vis" size="0.03" fromto="0.008 0 -0.15 0.005 0 -0.28"/>
              <geom name="left_shin_collision" class="col" size="0.043" fromto="0.01 0 -0.02 0.006 0 -0.24"/>
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial mass="0.074" pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053"
                  diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="left_ankle_pitch_joint" class="m5020_dual" axis="0 1 0" range="-0.87267 0.5236"/>
                <geom class="vis_joint" size="0.02 0.022" zaxis="0 1 0"/>
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial mass="0.608" pos="0.026505 0 -0.016425" quat="-0.000481092 0.728482 -0.000618967 0.685065"
                    diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="left_ankle_roll_joint" class="m5020_dual" axis="1 0 0" range="-0.2618 0.2618"/>
                  <site name="left_foot" pos="0.04 0 -0.037"/>
                  <geom class="vis" type="box" size="0.088 0.032 0.011" pos="0.04 0 -0.024"/>
                  <geom class="vis" type="box" size="0.088 0.033 0.002" pos="0.04 0 -0.035" material="sole"/>
                  <geom name="left_instep_collision" class="col" size="0.02" fromto="-0.03 0 -0.017 0.11 0 -0.017"/>
                  <geom name="left_foot_heel_in" class="sole_point" pos="-0.04 -0.02 -0.029"/>
                  <geom name="left_foot_heel_out" class="sole_point" pos="-0.04 0.02 -0.029"/>
                  <geom name="left_foot_toe_in" class="sole_point" pos="0.12 -0.026 -0.029"/>
                  <geom name="left_foot_toe_out" class="sole_point" pos="0.12 0.026 -0.029"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ============================== right leg ============================= -->
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial mass="1.35" pos="0.002741 -0.047791 -0.02606" quat="0.954862 -0.293964 0.0302556 -0.030122"
          diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="right_hip_pitch_joint" class="m7520_14" axis="0 1 0" range="-2.5307 2.8798"/>
        <geom class="vis_joint" size="0.045 0.03" pos="0 -0.03 0" zaxis="0 1 0"/>
        <geom class="vis" size="0.03" fromto="0 -0.045 -0.005 0 -0.052 -0.03"/>
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial mass="1.52" pos="0.029812 0.001045 -0.087934" quat="0.977808 1.97119e-05 0.205576 0.0403793"
            diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="right_hip_roll_joint" class="m7520_22" axis="1 0 0" range="-2.9671 0.5236"/>
          <geom class="vis_joint" size="0.045 0.03" pos="0 0 0" zaxis="1 0 0"/>
          <geom class="vis" size="0.05" fromto="0.025 0 -0.02 0.025 0 -0.09"/>
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial mass="1.702" pos="-0.057709 0.010981 -0.15078" quat="0.751181 0.223482 0.15832 0.600598"
              diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="right_hip_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom class="vis" size="0.055" fromto="-0.005 0 -0.03 -0.065 0 -0.16" material="accent"/>
            <geom name="right_thigh_collision" class="col" size="0.055" fromto="0 0 -0.03 -0.06 0 -0.17"/>
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial mass="1.932" pos="0.005457 -0.003964 -0.12074" quat="0.923439 0.0345276 0.0116333 -0.382012"
                diaginertia="0.011374 0.0112843 0.00146452"/>
              <joint name="right_knee_joint" class="m7520_22" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom class="vis_joint" size="0.04 0.035" zaxis="0 1 0"/>
              <geom class="vis" size="0.042" fromto="0.01 0 -0.03 0.008 0 -0.15"/>
              <geom class="vis" size="0.03" fromto="0.008 0 -0.15 0.005 0 -0.28"/>
              <geom name="right_shin_collision" class="col" size="0.043" fromto="0.01 0 -0.02 0.006 0 -0.24"/>
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial mass="0.074" pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053"
                  diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="right_ankle_pitch_joint" class="m5020_dual" axis="0 1 0" range="-0.87267 0.5236"/>
                <geom class="vis_joint" size="0.02 0.022" zaxis="0 1 0"/>
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial mass="0.608" pos="0.026505 0 -0.016425" quat="0.000481092 0.728482 0.000618967 0.685065"
                    diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="right_ankle_roll_joint" class="m5020_dual" axis="1 0 0" range="-0.2618 0.2618"/>
                  <site name="right_foot" pos="0.04 0 -0.037"/>
                  <geom class="vis" type="box" size="0.088 0.032 0.011" pos="0.04 0 -0.024"/>
                  <geom class="vis" type="box" size="0.088 0.033 0.002" pos="0.04 0 -0.035" material="sole"/>
                  <geom name="right_instep_collision" class="col" size="0.02" fromto="-0.03 0 -0.017 0.11 0 -0.017"/>
                  <geom name="right_foot_heel_in" class="sole_point" pos="-0.04 0.02 -0.029"/>
                  <geom name="right_foot_heel_out" class="sole_point" pos="-0.04 -0.02 -0.029"/>
                  <geom name="right_foot_toe_in" class="sole_point" pos="0.12 0.026 -0.029"/>
                  <geom name="right_foot_toe_out" class="sole_point" pos="0.12 -0.026 -0.029"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ============================ waist, torso ============================ -->
      <body name="waist_yaw_link">
        <inertial mass="0.214" pos="0.003494 0.000233 0.018034" quat="0.289697 0.591001 -0.337795 0.672821"
          diaginertia="0.000163531 0.000107714 0.000102205"/>
        <joint name="waist_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.618 2.618"/>
        <geom class="vis_joint" size="0.05 0.018" pos="0 0 0.02"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.044">
          <inertial mass="0.086" pos="0 2.3e-05 0" quat="0.5 0.5 -0.5 0.5" diaginertia="8.245e-06 7.079e-06 6.339e-06"/>
          <joint name="waist_roll_joint" class="m5020_dual" axis="1 0 0" range="-0.52 0.52"/>
          <geom class="vis_joint" size="0.03 0.035" zaxis="1 0 0"/>
          <body name="torso_link">
            <inertial mass="7.818" pos="0.00203158 0.000339683 0.184568" quat="0.999803 -6.03319e-05 0.0198256 0.00131986"
              diaginertia="0.121847 0.109825 0.0273735"/>
            <joint name="waist_pitch_joint" class="m5020_dual" axis="0 1 0" range="-0.52 0.52"/>
            <site name="imu_in_torso" pos="-0.03959 -0.00224 0.14792"/>
            <geom class="vis" size="0.07" fromto="0.005 -0.03 0.09 0.005 0.03 0.09"/>
            <geom class="vis" type="box" size="0.075 0.11 0.085" pos="0.005 0 0.2"/>
            <geom class="vis" type="box" size="0.06 0.07 0.03" pos="0.065 0 0.2" material="accent"/>
            <geom class="vis_joint" size="0.03 0.03" pos="0 0 0.31"/>
            <geom class="vis" type="sphere" size="0.065" pos="0.01 0 0.41"/>
            <geom class="vis" type="box" size="0.012 0.045 0.02" pos="0.065 0 0.42" material="joint"/>
            <geom name="torso_collision" class="col" size="0.09" fromto="0.01 0 0.08 0.01 0 0.2"/>

            <!-- ============================ left arm ============================ -->
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.24778"
              quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial mass="0.718" pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225"
                diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="left_shoulder_pitch_joint" class="m5020" axis="0 1 0" range="-3.0892 2.6704"/>
              <geom class="vis_joint" size="0.035 0.025" pos="0 0.02 0" zaxis="0 1 0"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial mass="0.643" pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.00710317 0.712604"
                  diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="left_shoulder_roll_joint" class="m5020" axis="1 0 0" range="-1.5882 2.2515"/>
                <geom class="vis_joint" size="0.033 0.025" zaxis="1 0 0"/>
                <geom class="vis" size="0.033" fromto="0 0.004 -0.025 0 0.006 -0.09"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial mass="0.734" pos="0.010773 -0.002949 -0.072009" quat="0.716879 -0.0964829 -0.0679942 0.687134"
                    diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="left_shoulder_yaw_joint" class="m5020" axis="0 0 1" range="-2.618 2.618"/>
                  <geom class="vis" size="0.032" fromto="0 0 -0.01 0.012 0 -0.07" material="accent"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial mass="0.6" pos="0.064956 0.004454 -0.010062" quat="0.541765 0.636132 0.388821 0.388129"
                      diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="left_elbow_joint" class="m5020" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom class="vis_joint" size="0.03 0.03" zaxis="0 1 0"/>
                    <geom class="vis" size="0.028" fromto="0.01 0 -0.01 0.09 0.002 -0.01"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial mass="0.085445" pos="0.0171394 0.000537591 4.8864e-07" quat="0.575338 0.411667 -0.574906 0.411094"
                        diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="left_wrist_roll_joint" class="m5020" axis="1 0 0" range="-1.97222 1.97222"/>
                      <geom class="vis_joint" size="0.027 0.018" pos="0.018 0 0" zaxis="1 0 0"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial mass="0.48405" pos="0.0229999 -0.00111685 -0.00111658" quat="0.249998 0.661363 0.293036 0.643608"
                          diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="left_wrist_pitch_joint" class="m4010" axis="0 1 0" range="-1.61443 1.61443"/>
                        <geom class="vis" size="0.026" fromto="0 0 0 0.04 0 0"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial mass="0.254576" pos="0.0708244 0.000191745 0.00161742" quat="0.510571 0.526295 0.468078 0.493188"
                            diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="left_wrist_yaw_joint" class="m4010" axis="0 0 1" range="-1.61443 1.61443"/>
                          <site name="left_palm" pos="0.08 0 0"/>
                          <geom class="vis_joint" size="0.025 0.02" pos="0.02 0 0"/>
                          <geom class="vis" type="box" size="0.045 0.018 0.035" pos="0.09 -0.005 0" material="joint"/>
                          <geom name="left_hand_collision" class="col" size="0.035" fromto="0.07 0 0 0.15 -0.02 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>

            <!-- ============================ right arm =========================== -->
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.24778"
              quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial mass="0.718" pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152"
                diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="right_shoulder_pitch_joint" class="m5020" axis="0 1 0" range="-3.0892 2.6704"/>
              <geom class="vis_joint" size="0.035 0.025" pos="0 -0.02 0" zaxis="0 1 0"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial mass="0.643" pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.00710317 -0.0196223 0.701256"
                  diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="right_shoulder_roll_joint" class="m5020" axis="1 0 0" range="-2.2515 1.5882"/>
                <geom class="vis_joint" size="0.033 0.025" zaxis="1 0 0"/>
                <geom class="vis" size="0.033" fromto="0 -0.004 -0.025 0 -0.006 -0.09"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial mass="0.734" pos="0.010773 0.002949 -0.072009" quat="0.687134 -0.0679942 -0.0964829 0.716879"
                    diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="right_shoulder_yaw_joint" class="m5020" axis="0 0 1" range="-2.618 2.618"/>
                  <geom class="vis" size="0.032" fromto="0 0 -0.01 0.012 0 -0.07" material="accent"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial mass="0.6" pos="0.064956 -0.004454 -0.010062" quat="0.388129 0.388821 0.636132 0.541765"
                      diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="right_elbow_joint" class="m5020" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom class="vis_joint" size="0.03 0.03" zaxis="0 1 0"/>
                    <geom class="vis" size="0.028" fromto="0.01 0 -0.01 0.09 -0.002 -0.01"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial mass="0.085445" pos="0.0171394 -0.000537591 4.8864e-07" quat="0.411667 0.575338 -0.411094 0.574906"
                        diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="right_wrist_roll_joint" class="m5020" axis="1 0 0" range="-1.97222 1.97222"/>
                      <geom class="vis_joint" size="0.027 0.018" pos="0.018 0 0" zaxis="1 0 0"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial mass="0.48405" pos="0.0229999 0.00111685 -0.00111658" quat="0.643608 0.293036 0.661363 0.249998"
                          diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="right_wrist_pitch_joint" class="m4010" axis="0 1 0" range="-1.61443 1.61443"/>
                        <geom class="vis" size="0.026" fromto="0 0 0 0.04 0 0"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial mass="0.254576" pos="0.0708244 -0.000191745 0.00161742" quat="0.493188 0.468078 0.526295 0.510571"
                            diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="right_wrist_yaw_joint" class="m4010" axis="0 0 1" range="-1.61443 1.61443"/>
                          <site name="right_palm" pos="0.08 0 0"/>
                          <geom class="vis_joint" size="0.025 0.02" pos="0.02 0 0"/>
                          <geom class="vis" type="box" size="0.045 0.018 0.035" pos="0.09 0.005 0" material="joint"/>
                          <geom name="right_hand_collision" class="col" size="0.035" fromto="0.07 0 0 0.15 0.02 0"/>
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
    </body>
  </worldbody>

  <!-- Self-collision: only the pairs that motion tracking actually runs into (legs crossing,
       hands brushing the thighs or the chest, clapping). condim 1: frictionless, one row each. -->
  <contact>
    <pair name="feet_cross" geom1="left_instep_collision" geom2="right_instep_collision" condim="1"/>
    <pair name="shins_cross" geom1="left_shin_collision" geom2="right_shin_collision" condim="1"/>
    <pair name="left_foot_right_shin" geom1="left_instep_collision" geom2="right_shin_collision" condim="1"/>
    <pair name="right_foot_left_shin" geom1="right_instep_collision" geom2="left_shin_collision" condim="1"/>
    <pair name="left_hand_thigh" geom1="left_hand_collision" geom2="left_thigh_collision" condim="1"/>
    <pair name="right_hand_thigh" geom1="right_hand_collision" geom2="right_thigh_collision" condim="1"/>
    <pair name="left_hand_torso" geom1="left_hand_collision" geom2="torso_collision" condim="1"/>
    <pair name="right_hand_torso" geom1="right_hand_collision" geom2="torso_collision" condim="1"/>
    <pair name="hands" geom1="left_hand_collision" geom2="right_hand_collision" condim="1"/>
  </contact>

  <actuator>
    <position name="left_hip_pitch_joint" joint="left_hip_pitch_joint" class="m7520_14"/>
    <position name="left_hip_roll_joint" joint="left_hip_roll_joint" class="m7520_22"/>
    <position name="left_hip_yaw_joint" joint="left_hip_yaw_joint" class="m7520_14"/>
    <position name="left_knee_joint" joint="left_knee_joint" class="m7520_22"/>
    <position name="left_ankle_pitch_joint" joint="left_ankle_pitch_joint" class="m5020_dual"/>
    <position name="left_ankle_roll_joint" joint="left_ankle_roll_joint" class="m5020_dual"/>
    <position name="right_hip_pitch_joint" joint="right_hip_pitch_joint" class="m7520_14"/>
    <position name="right_hip_roll_joint" joint="right_hip_roll_joint" class="m7520_22"/>
    <position name="right_hip_yaw_joint" joint="right_hip_yaw_joint" class="m7520_14"/>
    <position name="right_knee_joint" joint="right_knee_joint" class="m7520_22"/>
    <position name="right_ankle_pitch_joint" joint="right_ankle_pitch_joint" class="m5020_dual"/>
    <position name="right_ankle_roll_joint" joint="right_ankle_roll_joint" class="m5020_dual"/>
    <position name="waist_yaw_joint" joint="waist_yaw_joint" class="m7520_14"/>
    <position name="waist_roll_joint" joint="waist_roll_joint" class="m5020_dual"/>
    <position name="waist_pitch_joint" joint="waist_pitch_joint" class="m5020_dual"/>
    <position name="left_shoulder_pitch_joint" joint="left_shoulder_pitch_joint" class="m5020"/>
    <position name="left_shoulder_roll_joint" joint="left_shoulder_roll_joint" class="m5020"/>
    <position name="left_shoulder_yaw_joint" joint="left_shoulder_yaw_joint" class="m5020"/>
    <position name="left_elbow_joint" joint="left_elbow_joint" class="m5020"/>
    <position name="left_wrist_roll_joint" joint="left_wrist_roll_joint" class="m5020"/>
    <position name="left_wrist_pitch_joint" joint="left_wrist_pitch_joint" class="m4010"/>
    <position name="left_wrist_yaw_joint" joint="left_wrist_yaw_joint" class="m4010"/>
    <position name="right_shoulder_pitch_joint" joint="right_shoulder_pitch_joint" class="m5020"/>
    <position name="right_shoulder_roll_joint" joint="right_shoulder_roll_joint" class="m5020"/>
    <position name="right_shoulder_yaw_joint" joint="right_shoulder_yaw_joint" class="m5020"/>
    <position name="right_elbow_joint" joint="right_elbow_joint" class="m5020"/>
    <position name="right_wrist_roll_joint" joint="right_wrist_roll_joint" class="m5020"/>
    <position name="right_wrist_pitch_joint" joint="right_wrist_pitch_joint" class="m4010"/>
    <position name="right_wrist_yaw_joint" joint="right_wrist_yaw_joint" class="m4010"/>
  </actuator>

  <sensor>
    <gyro name="gyro_pelvis" site="imu_in_pelvis"/>
    <accelerometer name="accelerometer_pelvis" site="imu_in_pelvis"/>
    <velocimeter name="local_linvel_pelvis" site="imu_in_pelvis"/>
    <framequat name="orientation_pelvis" objtype="site" objname="imu_in_pelvis"/>
    <framezaxis name="upvector_pelvis" objtype="site" objname="imu_in_pelvis"/>
    <framelinvel name="global_linvel_pelvis" objtype="site" objname="imu_in_pelvis"/>
    <frameangvel name="global_angvel_pelvis" objtype="site" objname="imu_in_pelvis"/>
    <gyro name="gyro_torso" site="imu_in_torso"/>
    <accelerometer name="accelerometer_torso" site="imu_in_torso"/>
    <velocimeter name="local_linvel_torso" site="imu_in_torso"/>
    <framequat name="orientation_torso" objtype="site" objname="imu_in_torso"/>
    <framezaxis name="upvector_torso" objtype="site" objname="imu_in_torso"/>
    <framelinvel name="global_linvel_torso" objtype="site" objname="imu_in_torso"/>
    <frameangvel name="global_angvel_torso" objtype="site" objname="imu_in_torso"/>
  </sensor>

  <!-- Pelvis heights put the lowest sole sphere 0.5 mm above the floor (mj_kinematics).
       ctrl = the joint angles, so zero action holds the pose. -->
  <keyframe>
    <key name="home"
      qpos="0 0 0.7867 1 0 0 0
            -0.1 0 0 0.3 -0.2 0  -0.1 0 0 0.3 -0.2 0
            0 0 0
            0.2 0.2 0 1.28 0 0 0  0.2 -0.2 0 1.28 0 0 0"
      ctrl="-0.1 0 0 0.3 -0.2 0  -0.1 0 0 0.3 -0.2 0
            0 0 0
            0.2 0.2 0 1.28 0 0 0  0.2 -0.2 0 1.28 0 0 0"/>
    <key name="knees_bent"
      qpos="0 0 0.7594 1 0 0 0
            -0.312 0 0 0.669 -0.363 0  -0.312 0 0 0.669 -0.363 0
            0 0 0.073
            0.2 0.2 0 0.6 0 0 0  0.2 -0.2 0 0.6 0 0 0"
      ctrl="-0.312 0 0 0.669 -0.363 0  -0.312 0 0 0.669 -0.363 0
            0 0 0.073
            0.2 0.2 0 0.6 0 0 0  0.2 -0.2 0 0.6 0 0 0"/>
  </keyframe>
</mujoco>
