<?xml version="1.0"?>
<!-- The spray controller with the paper's robot naming: a Kinova Gen3 driven by ros_control in
     the my_gen3 namespace and the tracked vehicle's velocity controller in viv.
     vinespray-ros launch paper_robot.launch row:=examples/rows/paper_row.yaml
     With sim:=true the bundled robot stands in for the hardware under the same names. -->
<launch>
  <arg name="row" doc="row file (.yaml or .csv)"/>
  <arg name="config" default="" doc="run configuration (YAML); empty: defaults"/>
  <arg name="odom_offset" default="0.0" doc="[m] row x of the odometry origin"/>
  <arg name="log_dir" default="" doc="the controller writes its run log here"/>
  <arg name="bag" default="false" doc="also write run.bag and run.mcap into log_dir"/>
  <arg name="exit_when_done" default="false" doc="the controller exits after the row (code 0) or on a safe stop it does not resume from (code 3); vinespray-ros launch then ends the launch"/>
  <arg name="sim" default="false" doc="start the bundled simulated robot instead of hardware"/>
  <arg name="plant" default="physics" doc="with sim:=true: kinematic or physics"/>
  <arg name="lockstep" default="false" doc="needs sim:=true: the robot waits for each step, the controller for its state"/>

  <arg name="joint_states" default="/my_gen3/joint_states" doc="remap: arm encoders"/>
  <arg name="joint_command" default="/my_gen3/joint_group_velocity_controller/command" doc="remap: joint velocities"/>
  <arg name="odom" default="/viv/viv_velocity_controller/odom" doc="remap: base odometry"/>
  <arg name="cmd_vel" default="/viv/viv_velocity_controller/cmd_vel" doc="remap: base velocity"/>
  <arg name="pump" default="/sprayer/pump" doc="remap: pump on/off"/>

  <param name="/use_sim_time" value="$(arg sim)"/>

  <node pkg="vinespray_ros" type="vinespray_node" name="spray_controller" args="controller"
        output="screen">
    <remap from="joint_states" to="$(arg joint_states)"/>
    <remap from="joint_group_velocity_controller/command" to="$(arg joint_command)"/>
    <remap from="odom" to="$(arg odom)"/>
    <remap from="cmd_vel" to="$(arg cmd_vel)"/>
    <remap from="pump" to="$(arg pump)"/>
    <param name="row" value="$(arg row)"/>
    <param name="config" value="$(arg config)"/>
    <param name="odom_offset" value="$(arg odom_offset)"/>
    <param name="log_dir" value="$(arg log_dir)"/>
    <param name="bag" value="$(arg bag)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
  </node>

  <node if="$(arg sim)" pkg="vinespray_ros" type="vinespray_node" name="sim_robot" args="sim"
        output="screen">
    <remap from="joint_states" to="$(arg joint_states)"/>
    <remap from="joint_group_velocity_controller/command" to="$(arg joint_command)"/>
    <remap from="odom" to="$(arg odom)"/>
    <remap from="cmd_vel" to="$(arg cmd_vel)"/>
    <remap from="pump" to="$(arg pump)"/>
    <param name="row" value="$(arg row)"/>
    <param name="config" value="$(arg config)"/>
    <param name="plant" value="$(arg plant)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
  </node>
</launch>
