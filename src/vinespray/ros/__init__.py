"""ROS adapter: the spray controller and the simulated robot as ROS 1 nodes.

This package is the only place that imports rospy or ROS message packages, and the core never
imports it. ``names`` and ``settings`` are plain Python (no ROS needed); ``conversions`` turns ROS
messages into vinespray types and back (pure functions on the message objects); the nodes in
``controller_node`` and ``sim_node`` are the rospy plumbing around them. ``vinespray-ros`` (see
:mod:`vinespray.ros.cli`) starts them; ``docs/ros.md`` lists topics and parameters.
"""
