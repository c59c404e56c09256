# vision_msgs 4.1.1 (github.com/ros-perception/vision_msgs), Apache License 2.0: interface definition, fields only
string class_id
float64 score
