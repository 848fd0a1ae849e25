<!--
  Doosan A0509 with a parallel gripper, for MuJoCo and any MJCF reader.

  Kinematics are the A0509's published modified Denavit-Hartenberg parameters
  (d1 = 0.1555 m, a2 = 0.409 m, d4 = 0.367 m, d6 = 0.124 m, no lateral offsets), re-expressed
  with every joint frame aligned to the world in the zero pose (arm pointing straight up), and
  its joint ranges: +-360 deg on joints 1, 2, 4, 5, 6 and +-150 deg on joint 3. Joint 4 sits
  halfway along the forearm, joint 6 0.060 m beyond the wrist centre, the flange 0.124 m beyond
  it. Links are capsules of water density (about 15 kg in all): collision shapes, not the
  vendor's meshes.

  The gripper is not an A0509 part: a 30 mm palm box on the flange and two finger pads
  (16 x 40 x 45 mm) on slide joints closing along the tool x axis, each travelling 0..45 mm
  from the centre line (0..90 mm opening). The pads have friction 1.5 and torsional friction
  (condim 4), which stops a pinched cube from pivoting between them. The tool centre point lies
  between the pads, 32 mm below the palm (0.126 m from joint 6 along the tool z axis).
  Gravity compensation is on for every body and joint.
-->
<mujoco model="a0509">
  <compiler angle="radian"/>
  <default>
    <joint armature="0.1" actuatorgravcomp="true"/>
    <geom density="1000" friction="1 0.005 0.0001"/>
  </default>
  <worldbody>
    <body name="link1" pos="0 0 0" gravcomp="1">
      <joint name="joint1" type="hinge" axis="0 0 1" range="-6.283185307 6.283185307" actuatorfrcrange="-200 200"/>
      <geom name="link1" type="capsule" fromto="0 0 0.06 0 0 0.1355" size="0.06"/>
      <body name="link2" pos="0 0 0.1555" gravcomp="1">
        <joint name="joint2" type="hinge" axis="0 1 0" range="-6.283185307 6.283185307" actuatorfrcrange="-200 200"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0 0 0.369" size="0.05"/>
        <body name="link3" pos="0 0 0.409" gravcomp="1">
          <joint name="joint3" type="hinge" axis="0 1 0" range="-2.617993878 2.617993878" actuatorfrcrange="-200 200"/>
          <geom name="link3" type="capsule" fromto="0 0 0 0 0 0.1735" size="0.045"/>
          <body name="link4" pos="0 0 0.1835" gravcomp="1">
            <joint name="joint4" type="hinge" axis="0 0 1" range="-6.283185307 6.283185307" actuatorfrcrange="-200 200"/>
            <geom name="link4" type="capsule" fromto="0 0 0 0 0 0.1335" size="0.04"/>
            <body name="link5" pos="0 0 0.1835" gravcomp="1">
              <joint name="joint5" type="hinge" axis="0 1 0" range="-6.283185307 6.283185307" actuatorfrcrange="-200 200"/>
              <geom name="link5" type="capsule" fromto="0 0 0 0 0 0.03" size="0.035"/>
              <body name="link6" pos="0 0 0.06" gravcomp="1">
                <joint name="joint6" type="hinge" axis="0 0 1" range="-6.283185307 6.283185307" actuatorfrcrange="-200 200"/>
                <geom name="link6" type="capsule" fromto="0 0 0 0 0 0.029" size="0.035"/>
                <geom name="palm" type="box" pos="0 0 0.079" size="0.06 0.025 0.015"/>
                <body name="finger_l" pos="0 0 0.094" gravcomp="1">
                  <joint name="finger_joint_l" type="slide" axis="1 0 0" range="0 0.045" armature="0.01" actuatorfrcrange="-40 40"/>
                  <geom name="pad_l" type="box" pos="0.008 0 0.0225" size="0.008 0.02 0.0225" friction="1.5 0.01 0.0001" condim="4"/>
                </body>
                <body name="finger_r" pos="0 0 0.094" gravcomp="1">
                  <joint name="finger_joint_r" type="slide" axis="-1 0 0" range="0 0.045" armature="0.01" actuatorfrcrange="-40 40"/>
                  <geom name="pad_r" type="box" pos="-0.008 0 0.0225" size="0.008 0.02 0.0225" friction="1.5 0.01 0.0001" condim="4"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
