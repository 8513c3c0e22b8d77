"""Per-parcel measurement: rotation angle and "this way up" arrows, ours and the thesis's."""
