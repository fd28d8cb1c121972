"""The ground floor, torch-free: the one-line input error, the progress protocol every job reports
through, depth-disparity maths and the checks that a frame's images and hints agree."""
