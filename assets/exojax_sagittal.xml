<mujoco model="exojax_sagittal_harness">
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="0.005" integrator="implicitfast" iterations="4" ls_iterations="8"/>

  <worldbody>
    <geom name="floor" size="0 0 0.05" type="plane" contype="0" rgba="0.8 0.8 0.8 1"/>
    <camera name="side" quat="0.707107 0.707107 0 0" pos="0.3 -3.2 0.9"/>
    <light name="sun" pos="0 -2 3" dir="0 0.447214 -0.894427" type="directional"/>
    <body name="pelvis" pos="0 0 0.9571" gravcomp="0.698727">
      <inertial pos="-0.118115 0 0.274845" quat="0.999368 0 -0.0355417 0" mass="50.0136" diaginertia="3.38082 3.30336 0.939446"/>
      <joint name="pelvis_tx" type="slide" damping="50" axis="1 0 0"/>
      <joint name="pelvis_ty" type="slide"/>
      <joint name="pelvis_tilt" stiffness="1000" damping="100" axis="0 -1 0"/>
      <geom name="pelvis_geom" size="0.07 0.09" pos="-0.07 0 -0.03" quat="0.707107 0.707107 0 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.85 0.7 0.6 1" mass="0"/>
      <geom name="torso_geom" size="0.11 0.225222" pos="-0.12 0 0.325" quat="0.0222058 0 0.999753 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.85 0.7 0.6 1" mass="0"/>
      <geom name="head_geom" size="0.1 0.01" pos="-0.12 0 0.73" quat="0 1 0 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.85 0.7 0.6 1" mass="0"/>
      <geom name="exo_waist_geom" size="0.06 0.12" pos="-0.18 0 0" quat="0.707107 0.707107 0 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.2 0.3 0.6 1" mass="0"/>
      <body name="thigh_r" pos="-0.0707 -0.0835 -0.0661">
        <inertial pos="0 -0.0159272 -0.175309" quat="0.99983 -0.0184123 0 0" mass="11.3014" diaginertia="0.175831 0.169962 0.0491694"/>
        <joint name="hip_r" solreflimit="0.01" solimplimit="0.99 0.999" range="-0.523599 1.8326" armature="0.15" damping="1.5" frictionloss="2" axis="0 -1 0" limited="true"/>
        <geom name="thigh_r_geom" size="0.06 0.198" pos="0 0 -0.198" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.85 0.7 0.6 1" mass="0"/>
        <geom name="exo_thigh_r_geom" size="0.015 0.15" pos="0 -0.09 -0.2" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.2 0.3 0.6 1" mass="0"/>
        <body name="shank_r" pos="0 0 -0.396">
          <inertial pos="0 -0.0259241 -0.190531" quat="0.999938 -0.0111662 0 0" mass="5.2075" diaginertia="0.0795766 0.071655 0.0143967"/>
          <joint name="knee_r" solreflimit="0.01" solimplimit="0.99 0.999" range="-0.0872665 1.8326" armature="0.15" damping="1.5" frictionloss="2" axis="0 1 0" limited="true"/>
          <geom name="shank_r_geom" size="0.045 0.215" pos="0 0 -0.215" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.85 0.7 0.6 1" mass="0"/>
          <geom name="exo_shank_r_geom" size="0.015 0.165" pos="0 -0.09 -0.215" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.2 0.3 0.6 1" mass="0"/>
          <body name="foot_r" pos="0 0 -0.43">
            <inertial pos="0.0626107 -0.00370807 -0.0259535" quat="0.388085 0.585896 0.439841 0.559156" mass="2.1666" diaginertia="0.012317 0.0118531 0.00387815"/>
            <joint name="ankle_r" solreflimit="0.01" solimplimit="0.99 0.999" range="-0.610865 0.523599" armature="0.1" damping="1" frictionloss="1.5" axis="0 -1 0" limited="true"/>
            <geom name="foot_r_geom" size="0.03 0.105" pos="0.065 0 -0.04" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.85 0.7 0.6 1" mass="0"/>
            <geom name="heel_r" size="0.025" pos="-0.04 0 -0.04" conaffinity="0" group="2" solimp="0.9 0.99 0.005" rgba="0.1 0.1 0.1 1" mass="0"/>
            <geom name="toe_r" size="0.025" pos="0.17 0 -0.04" conaffinity="0" group="2" solimp="0.9 0.99 0.005" rgba="0.1 0.1 0.1 1" mass="0"/>
          </body>
        </body>
      </body>
      <body name="thigh_l" pos="-0.0707 0.0835 -0.0661">
        <inertial pos="0 0.0159272 -0.175309" quat="0.99983 0.0184123 0 0" mass="11.3014" diaginertia="0.175831 0.169962 0.0491694"/>
        <joint name="hip_l" solreflimit="0.01" solimplimit="0.99 0.999" range="-0.523599 1.8326" armature="0.15" damping="1.5" frictionloss="2" axis="0 -1 0" limited="true"/>
        <geom name="thigh_l_geom" size="0.06 0.198" pos="0 0 -0.198" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.6 0.5 1" mass="0"/>
        <geom name="exo_thigh_l_geom" size="0.015 0.15" pos="0 0.09 -0.2" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.2 0.3 0.6 1" mass="0"/>
        <body name="shank_l" pos="0 0 -0.396">
          <inertial pos="0 0.0259241 -0.190531" quat="0.999938 0.0111662 0 0" mass="5.2075" diaginertia="0.0795766 0.071655 0.0143967"/>
          <joint name="knee_l" solreflimit="0.01" solimplimit="0.99 0.999" range="-0.0872665 1.8326" armature="0.15" damping="1.5" frictionloss="2" axis="0 1 0" limited="true"/>
          <geom name="shank_l_geom" size="0.045 0.215" pos="0 0 -0.215" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.6 0.5 1" mass="0"/>
          <geom name="exo_shank_l_geom" size="0.015 0.165" pos="0 0.09 -0.215" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.2 0.3 0.6 1" mass="0"/>
          <body name="foot_l" pos="0 0 -0.43">
            <inertial pos="0.0626107 0.00370807 -0.0259535" quat="0.559156 0.439841 0.585896 0.388085" mass="2.1666" diaginertia="0.012317 0.0118531 0.00387815"/>
            <joint name="ankle_l" solreflimit="0.01" solimplimit="0.99 0.999" range="-0.610865 0.523599" armature="0.1" damping="1" frictionloss="1.5" axis="0 -1 0" limited="true"/>
            <geom name="foot_l_geom" size="0.03 0.105" pos="0.065 0 -0.04" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.6 0.5 1" mass="0"/>
            <geom name="heel_l" size="0.025" pos="-0.04 0 -0.04" conaffinity="0" group="2" solimp="0.9 0.99 0.005" rgba="0.1 0.1 0.1 1" mass="0"/>
            <geom name="toe_l" size="0.025" pos="0.17 0 -0.04" conaffinity="0" group="2" solimp="0.9 0.99 0.005" rgba="0.1 0.1 0.1 1" mass="0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="mt_hamstrings_r" springlength="0">
      <joint joint="hip_r" coef="0.065"/>
      <joint joint="knee_r" coef="-0.03"/>
    </fixed>
    <fixed name="mt_bifemsh_r" springlength="0">
      <joint joint="knee_r" coef="-0.028"/>
    </fixed>
    <fixed name="mt_glut_max_r" springlength="0">
      <joint joint="hip_r" coef="0.06"/>
    </fixed>
    <fixed name="mt_iliopsoas_r" springlength="0">
      <joint joint="hip_r" coef="-0.045"/>
    </fixed>
    <fixed name="mt_rect_fem_r" springlength="0">
      <joint joint="hip_r" coef="-0.04"/>
      <joint joint="knee_r" coef="0.045"/>
    </fixed>
    <fixed name="mt_vasti_r" springlength="0">
      <joint joint="knee_r" coef="0.045"/>
    </fixed>
    <fixed name="mt_gastroc_r" springlength="0">
      <joint joint="knee_r" coef="-0.02"/>
      <joint joint="ankle_r" coef="0.05"/>
    </fixed>
    <fixed name="mt_soleus_r" springlength="0">
      <joint joint="ankle_r" coef="0.05"/>
    </fixed>
    <fixed name="mt_tib_ant_r" springlength="0">
      <joint joint="ankle_r" coef="-0.037"/>
    </fixed>
    <fixed name="mt_hamstrings_l" springlength="0">
      <joint joint="hip_l" coef="0.065"/>
      <joint joint="knee_l" coef="-0.03"/>
    </fixed>
    <fixed name="mt_bifemsh_l" springlength="0">
      <joint joint="knee_l" coef="-0.028"/>
    </fixed>
    <fixed name="mt_glut_max_l" springlength="0">
      <joint joint="hip_l" coef="0.06"/>
    </fixed>
    <fixed name="mt_iliopsoas_l" springlength="0">
      <joint joint="hip_l" coef="-0.045"/>
    </fixed>
    <fixed name="mt_rect_fem_l" springlength="0">
      <joint joint="hip_l" coef="-0.04"/>
      <joint joint="knee_l" coef="0.045"/>
    </fixed>
    <fixed name="mt_vasti_l" springlength="0">
      <joint joint="knee_l" coef="0.045"/>
    </fixed>
    <fixed name="mt_gastroc_l" springlength="0">
      <joint joint="knee_l" coef="-0.02"/>
      <joint joint="ankle_l" coef="0.05"/>
    </fixed>
    <fixed name="mt_soleus_l" springlength="0">
      <joint joint="ankle_l" coef="0.05"/>
    </fixed>
    <fixed name="mt_tib_ant_l" springlength="0">
      <joint joint="ankle_l" coef="-0.037"/>
    </fixed>
  </tendon>

  <actuator>
    <general name="exo_hip_r" joint="hip_r" ctrlrange="-220 220" ctrllimited="true" forcelimited="true" forcerange="-220 220"/>
    <general name="exo_knee_r" joint="knee_r" ctrlrange="-220 220" ctrllimited="true" forcelimited="true" forcerange="-220 220"/>
    <general name="exo_ankle_r" joint="ankle_r" ctrlrange="-220 220" ctrllimited="true" forcelimited="true" forcerange="-220 220"/>
    <general name="exo_hip_l" joint="hip_l" ctrlrange="-220 220" ctrllimited="true" forcelimited="true" forcerange="-220 220"/>
    <general name="exo_knee_l" joint="knee_l" ctrlrange="-220 220" ctrllimited="true" forcelimited="true" forcerange="-220 220"/>
    <general name="exo_ankle_l" joint="ankle_l" ctrlrange="-220 220" ctrllimited="true" forcelimited="true" forcerange="-220 220"/>
    <general name="user_hip_r" joint="hip_r" ctrlrange="-150 150" ctrllimited="true" forcelimited="true" forcerange="-150 150"/>
    <general name="user_knee_r" joint="knee_r" ctrlrange="-150 150" ctrllimited="true" forcelimited="true" forcerange="-150 150"/>
    <general name="user_ankle_r" joint="ankle_r" ctrlrange="-120 120" ctrllimited="true" forcelimited="true" forcerange="-120 120"/>
    <general name="user_hip_l" joint="hip_l" ctrlrange="-150 150" ctrllimited="true" forcelimited="true" forcerange="-150 150"/>
    <general name="user_knee_l" joint="knee_l" ctrlrange="-150 150" ctrllimited="true" forcelimited="true" forcerange="-150 150"/>
    <general name="user_ankle_l" joint="ankle_l" ctrlrange="-120 120" ctrllimited="true" forcelimited="true" forcerange="-120 120"/>
    <general name="hamstrings_r" tendon="mt_hamstrings_r" lengthrange="0.0181286 0.0508286" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 2700 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 2700 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="bifemsh_r" tendon="mt_bifemsh_r" lengthrange="-0.0481369 0.00376308" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 804 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 804 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="glut_max_r" tendon="mt_glut_max_r" lengthrange="0.0103739 0.0544739" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 1944 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 1944 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="iliopsoas_r" tendon="mt_iliopsoas_r" lengthrange="-0.025 0.005" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 2342 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 2342 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="rect_fem_r" tendon="mt_rect_fem_r" lengthrange="0.0146969 0.0488969" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 1169 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 1169 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="vasti_r" tendon="mt_vasti_r" lengthrange="0.0332279 0.0593279" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 5000 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 5000 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="gastroc_r" tendon="mt_gastroc_r" lengthrange="-0.00627335 0.0117266" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 2500 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 2500 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="soleus_r" tendon="mt_soleus_r" lengthrange="0.000589969 0.01559" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 5137 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 5137 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="tib_ant_r" tendon="mt_tib_ant_r" lengthrange="-0.0148134 0.0145866" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 3000 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 3000 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="hamstrings_l" tendon="mt_hamstrings_l" lengthrange="0.0181286 0.0508286" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 2700 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 2700 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="bifemsh_l" tendon="mt_bifemsh_l" lengthrange="-0.0481369 0.00376308" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 804 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 804 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="glut_max_l" tendon="mt_glut_max_l" lengthrange="0.0103739 0.0544739" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 1944 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 1944 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="iliopsoas_l" tendon="mt_iliopsoas_l" lengthrange="-0.025 0.005" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 2342 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 2342 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="rect_fem_l" tendon="mt_rect_fem_l" lengthrange="0.0146969 0.0488969" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 1169 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 1169 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="vasti_l" tendon="mt_vasti_l" lengthrange="0.0332279 0.0593279" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 5000 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 5000 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="gastroc_l" tendon="mt_gastroc_l" lengthrange="-0.00627335 0.0117266" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 2500 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 2500 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="soleus_l" tendon="mt_soleus_l" lengthrange="0.000589969 0.01559" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 5137 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 5137 200 0.5 2.2239 10 1.2163 1.2"/>
    <general name="tib_ant_l" tendon="mt_tib_ant_l" lengthrange="-0.0148134 0.0145866" dyntype="muscle" dynprm="0.01 0.04" gaintype="muscle" biastype="muscle" gainprm="0.75 1.05 3000 200 0.5 2.2239 10 1.2163 1.2" biasprm="0.75 1.05 3000 200 0.5 2.2239 10 1.2163 1.2"/>
  </actuator>
</mujoco>
