cmake_minimum_required(VERSION 3.16)
project(mill_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Setpoint.msg"
  "msg/AxisCommand.msg"
  "msg/ContourError.msg"
  "msg/Fault.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

# The ROS 2 wheels on PyPI were built in a manylinux container: their exported
# *__rosidl_generator_py targets name include directories under /opt/python/...
# that do not exist here, and CMake's generate step refuses them. Point those
# targets at this interpreter's Python and NumPy headers instead. On a regular
# ROS 2 install no target matches and this block does nothing.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
foreach(_dep std_msgs geometry_msgs builtin_interfaces)
  foreach(_gen rosidl_generator_py)
    set(_tgt "${_dep}::${_dep}__${_gen}")
    if(TARGET ${_tgt})
      get_target_property(_inc ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
      if(_inc AND "${_inc}" MATCHES "/opt/python/")
        set_target_properties(${_tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES
          "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
      endif()
    endif()
  endforeach()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
