<?xml version="1.0"?>
<!--
  UR5e kinematic model for prediflow, written by the prediflow authors.

  Source of the numbers: Universal Robots, "DH parameters for calculations of kinematics and
  dynamics" (universal-robots.com/articles/ur/application-installation/
  dh-parameters-for-calculations-of-kinematics-and-dynamics/), UR5e row:
    d1 = 0.1625, a2 = -0.425, a3 = -0.3922, d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 m,
    alpha = (pi/2, 0, 0, pi/2, -pi/2, 0), all other a_i, d_i zero.
  Joint ranges and speeds: UR5e technical specifications (+-360 deg, 180 deg/s on every joint);
  the elbow is restricted here to +-180 deg, which is what the arm can reach without hitting itself.

  Construction (standard DH, T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)): the frame of the child
  link of joint i equals DH frame i-1 rotated by Rz(q_i), so the origin of joint i+1 inside link i
  is the fixed part Tz(d_i) Tx(a_i) Rx(alpha_i), i.e. xyz = (a_i, 0, d_i), rpy = (alpha_i, 0, 0).
  Link frames therefore sit on the DH frames:
    base_link = DH0, upper_arm_link = DH1 (shoulder), forearm_link = DH2 (elbow),
    wrist_1_link = DH3, wrist_2_link = DH4, wrist_3_link = DH5, flange = DH6 (tool flange),
  and tool_tip is the centre between the fingertips of a parallel gripper 0.15 m beyond the flange
  along its z axis. Geometry is a set of plain cylinders (for drawing only).
-->
<robot name="ur5e">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.08"/></geometry>
    </visual>
  </link>
  <link name="shoulder_link">
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </visual>
  </link>
  <link name="upper_arm_link">
    <visual>
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.425"/></geometry>
    </visual>
  </link>
  <link name="forearm_link">
    <visual>
      <origin xyz="-0.1961 0 0.007" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
    </visual>
  </link>
  <link name="wrist_1_link">
    <visual>
      <origin xyz="0 0 0.0667" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.1333"/></geometry>
    </visual>
  </link>
  <link name="wrist_2_link">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.0997"/></geometry>
    </visual>
  </link>
  <link name="wrist_3_link">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.0996"/></geometry>
    </visual>
  </link>
  <link name="flange">
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.15"/></geometry>
    </visual>
  </link>
  <link name="tool_tip"/>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>
  <joint name="tool_tip_joint" type="fixed">
    <parent link="flange"/>
    <child link="tool_tip"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
</robot>
