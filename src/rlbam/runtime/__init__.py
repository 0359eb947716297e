"""The 30 Hz gaze runtime: perceived scenes in, gaze decisions out (numpy only, no torch)."""
