# vision_msgs 4.1.1 (github.com/ros-perception/vision_msgs), Apache License 2.0: interface definition, fields only
std_msgs/Header header
Detection3D[] detections
