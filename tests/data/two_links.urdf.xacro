<?xml version="1.0"?>
<!-- A two-link arm written with one xacro macro (each link a cylinder along its own z). -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="two_links">
  <xacro:property name="radius" value="0.05"/>
  <xacro:macro name="arm_link" params="name length">
    <link name="${name}">
      <collision>
        <origin xyz="0 0 ${length / 2}"/>
        <geometry><cylinder radius="${radius}" length="${length}"/></geometry>
      </collision>
    </link>
  </xacro:macro>
  <xacro:arm_link name="lower" length="0.4"/>
  <xacro:arm_link name="upper" length="0.3"/>
  <joint name="elbow" type="revolute">
    <parent link="lower"/>
    <child link="upper"/>
    <origin xyz="0 0 0.4"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="1.5" effort="10"/>
  </joint>
</robot>
