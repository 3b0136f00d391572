cmake_minimum_required(VERSION 3.8)
project(msbs_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

# The ROS 2 wheels on PyPI export include directories of the machine that built them
# (/opt/python/...). CMake refuses imported targets that name non-existent include directories,
# so drop those entries from the *__rosidl_generator_py targets this package links against.
# On a normal ROS 2 install every entry exists and nothing changes.
foreach(_dep builtin_interfaces std_msgs)
  foreach(_suffix rosidl_generator_py rosidl_typesupport_c rosidl_generator_c)
    set(_target "${_dep}::${_dep}__${_suffix}")
    if(TARGET ${_target})
      get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
      if(_dirs)
        set(_kept "")
        foreach(_dir IN LISTS _dirs)
          if(EXISTS "${_dir}" OR _dir MATCHES "^\\$<")
            list(APPEND _kept "${_dir}")
          endif()
        endforeach()
        set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
      endif()
    endif()
  endforeach()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Measurement.msg"
  "msg/VoltageCommand.msg"
  "msg/PlantTruth.msg"
  "msg/ControllerStatus.msg"
  "msg/RecordBatch.msg"
  "msg/MatchedWriters.msg"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
