<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deorbit_guidance</name>
  <version>0.1.0</version>
  <description>Autonomous optimal finite-thrust deorbit guidance (Baldwin 2010) for ROS 2: guidance node and simulated plant.</description>
  <maintainer email="deorbit@example.com">deorbit guidance team</maintainer>
  <license>Apache-2.0</license>

  <!-- what the code imports; the pinned PyPI versions are in requirements.txt -->
  <exec_depend>rclpy</exec_depend>
  <!-- share.py: the share files (config/, bags/) of a colcon or ROS install -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>deorbit_msgs</exec_depend>
  <!-- the installed launch file, share/deorbit_guidance/launch/deorbit_sim.launch.py (ros2 launch) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- compiled arc kernels (PyPI: numba) -->
  <exec_depend>python3-numba</exec_depend>
  <!-- recording: MCAP bags (PyPI: mcap) and their metadata.yaml (PyPI: pyyaml) -->
  <exec_depend>python3-mcap</exec_depend>
  <!-- reading a bag recorded under an older message definition (PyPI: mcap-ros2-support) -->
  <exec_depend>python3-mcap-ros2-support</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- run reports (PyPI: matplotlib) -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- the convex (SOCP) method, deorbit_guidance/convex (PyPI: cvxpy, clarabel) -->
  <exec_depend>python3-cvxpy</exec_depend>
  <exec_depend>python3-clarabel</exec_depend>
  <!-- Monte Carlo campaigns and the validate/compare fan-out on dask.distributed (PyPI: dask,
       distributed), their rows as Parquet (PyPI: pyarrow) -->
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- an independent bag reader in the tests (PyPI: rosbags; mcap-ros2-support is a run dependency) -->
  <test_depend>python3-rosbags</test_depend>
  <!-- property-based fuzzing (validation/fuzz.py, tests/test_fuzz.py; PyPI: hypothesis) -->
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>builtin_interfaces</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>rosidl_runtime_py</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
