# People as keypoints (cobotsafe, docs/monitor-io.md §5): every person seen at header.stamp, robot base frame.
# keypoint_set: the set's name ("coco17", "body25", "mocap23"); positions: P x K x 3 [m], person by person,
# keypoints in the set's order, x y z each; ids: one track id per person; confidence: P x K in [0, 1], or
# empty (all keypoints valid).

std_msgs/Header header
string keypoint_set
uint32[] ids
float64[] positions
float32[] confidence
