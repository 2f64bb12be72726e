// The generated C types of sdk/idl (ROS 2 names: pkg_msg_dds__Type_) in one include.
#pragma once

#include <dds/dds.h>

#include "builtin_interfaces.h"
#include "diagnostic_msgs.h"
#include "sensor_msgs.h"
#include "smodp_msgs.h"
#include "std_msgs.h"
#include "trajectory_msgs.h"
