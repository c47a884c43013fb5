std_msgs/Header header
AccelWithCovariance accel
================================================================================
MSG: geometry_msgs/AccelWithCovariance
Accel accel
float64[36] covariance
================================================================================
MSG: geometry_msgs/Accel
Vector3  linear
Vector3  angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
