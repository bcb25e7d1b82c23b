"""What a run writes: the rendered overlay video and the JSON export."""
