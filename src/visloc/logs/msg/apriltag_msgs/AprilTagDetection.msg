# apriltag_msgs 2.0.1 (github.com/christianrauch/apriltag_msgs), MIT License: interface definition, fields only
string family
int32 id
int32 hamming
float32 goodness
float32 decision_margin
Point centre
Point[4] corners
float64[9] homography
