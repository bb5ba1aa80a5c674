cmake_minimum_required(VERSION 3.16)
project(dgn_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/InstanceObservation.msg"
  "msg/InstanceObservationArray.msg"
  "msg/IkgNode.msg"
  "msg/IkgEdge.msg"
  "msg/IkgSnapshot.msg"
  "msg/CategoryPrior.msg"
  "msg/CategoryPriorList.msg"
  "msg/DiscreteAction.msg"
  "srv/QueryPriors.srv"
  "srv/PlanPath.srv"
  "srv/DescribeGoalImage.srv"
  "srv/LoadEpisode.srv"
  "srv/GetIkg.srv"
  "action/NavigateToImage.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs nav_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
