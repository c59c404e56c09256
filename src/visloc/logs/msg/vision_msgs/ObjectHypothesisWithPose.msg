# vision_msgs 4.1.1 (github.com/ros-perception/vision_msgs), Apache License 2.0: interface definition, fields only
ObjectHypothesis hypothesis
geometry_msgs/PoseWithCovariance pose
