cmake_minimum_required(VERSION 3.8)
project(flatfloor_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ThrusterCommand.msg"
  "msg/ContinuousCommand.msg"
  "msg/Estimate.msg"
  "msg/Trajectory.msg"
  "srv/PlanTrajectory.srv"
  DEPENDENCIES std_msgs
)
ament_package()
