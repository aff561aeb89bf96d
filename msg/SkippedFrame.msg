# A frame of a bag that was not evaluated, and why (riskaware_nav/evaluation/frames.py).

uint8 REASON_UNUSABLE_FRAME=1   # the bag's image or its labels are missing or cannot be decoded
uint8 REASON_UNUSABLE_LABELS=2  # the labels give no ground-truth cost map or start/goal pairs
uint8 REASON_NO_MAP=3           # no cost map made with a requested setting came (timeout, refused)
uint8 REASON_NO_PROJECTION=4    # a flight evaluation could not project the frame (no pose, ...)

uint32 index                    # the frame's index: images in the order of the bag
builtin_interfaces/Time stamp   # the frame's header stamp; 0 where the bag lost it
uint8 reason                    # a REASON_* value
string detail                   # the reason in words
