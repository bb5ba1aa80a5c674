# One action of the paper's discrete action space (Sec. IV-A).
#
# MoveAhead, MoveLeft, MoveRight translate by the configured step (default 0.25 m);
# RotateLeft, RotateRight turn by the configured angle (default 90 degrees); Done ends the episode.
string MOVE_AHEAD=MoveAhead
string MOVE_LEFT=MoveLeft
string MOVE_RIGHT=MoveRight
string ROTATE_LEFT=RotateLeft
string ROTATE_RIGHT=RotateRight
string DONE=Done

std_msgs/Header header
string action
# Monotonic sequence number of the command, so that a consumer can detect gaps and repeats.
uint64 sequence
