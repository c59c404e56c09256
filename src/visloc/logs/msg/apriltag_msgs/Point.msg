# apriltag_msgs 2.0.1 (github.com/christianrauch/apriltag_msgs), MIT License: interface definition, fields only
float64 x
float64 y
