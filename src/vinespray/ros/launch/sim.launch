<?xml version="1.0"?>
<!-- The bundled simulated robot and the spray controller, on sim time (/clock from the robot).
     vinespray-ros launch sim.launch row:=examples/rows/demo_row.yaml [plant:=physics] ... -->
<launch>
  <arg name="row" doc="row file (.yaml or .csv)"/>
  <arg name="config" default="" doc="run configuration (YAML); empty: defaults"/>
  <arg name="plant" default="kinematic" doc="robot model: kinematic or physics (MuJoCo)"/>
  <arg name="real_time_factor" default="1.0" doc="sim seconds per wall second (0: fastest, only with lockstep:=true)"/>
  <arg name="lockstep" default="false" doc="deterministic: the robot waits for each step's commands, the controller for each step's state"/>
  <arg name="log_dir" default="" doc="the controller writes its run log here"/>
  <arg name="bag" default="false" doc="also write run.bag and run.mcap into log_dir"/>
  <arg name="robot_log" default="" doc="the robot writes its own log (.npz) here"/>
  <arg name="exit_when_done" default="false" doc="the controller exits after the row (code 0) or on a safe stop it does not resume from (code 3); vinespray-ros launch then ends the launch"/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="vinespray_ros" type="vinespray_node" name="robot" args="sim" output="screen">
    <param name="row" value="$(arg row)"/>
    <param name="config" value="$(arg config)"/>
    <param name="plant" value="$(arg plant)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
    <param name="log" value="$(arg robot_log)"/>
  </node>

  <node pkg="vinespray_ros" type="vinespray_node" name="controller" args="controller"
        output="screen">
    <param name="row" value="$(arg row)"/>
    <param name="config" value="$(arg config)"/>
    <param name="log_dir" value="$(arg log_dir)"/>
    <param name="bag" value="$(arg bag)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
  </node>
</launch>
