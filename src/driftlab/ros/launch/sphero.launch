<launch>
  <!-- One real Sphero: sphero_ros's driver (package sphero_node, node sphero.py) in the
       robot's namespace, where driftlab's nodes expect it (/sphero_gpr/cmd_vel, ...).
       Included once per robot by real.launch.  The original driver connects to the first
       Sphero it finds; with several robots use a driver fork that takes the robot's
       Bluetooth address and pass it as `address` (it is set as the private parameter
       ~address; rename it to the fork's own). -->
  <arg name="robot"/>                               <!-- e.g. gpr: the namespace is sphero_gpr -->
  <arg name="address" default=""/>
  <arg name="cmd_vel_timeout" default="0.6"/>       <!-- the driver stops the robot after this, s -->

  <group ns="sphero_$(arg robot)">
    <node pkg="sphero_node" type="sphero.py" name="sphero" output="screen">
      <param name="cmd_vel_timeout" type="double" value="$(arg cmd_vel_timeout)"/>
      <param if="$(eval address != '')" name="address" value="$(arg address)"/>
    </node>
  </group>
</launch>
