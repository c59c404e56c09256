# vision_msgs 4.1.1 (github.com/ros-perception/vision_msgs), Apache License 2.0: interface definition, fields only
geometry_msgs/Pose center
geometry_msgs/Vector3 size
