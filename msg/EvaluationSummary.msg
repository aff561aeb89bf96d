# Result of replaying a bag through the graph: every frame evaluated or reported skipped.

std_msgs/Header header
string bag                      # path of the replayed bag
uint32 frames_total
uint32 frames_evaluated
uint32 frames_skipped
SkippedFrame[] skipped          # each skipped frame with its reason
MethodResult[] results
