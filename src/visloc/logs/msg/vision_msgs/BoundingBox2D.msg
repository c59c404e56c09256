# vision_msgs 4.1.1 (github.com/ros-perception/vision_msgs), Apache License 2.0: interface definition, fields only
vision_msgs/Pose2D center
float64 size_x
float64 size_y
