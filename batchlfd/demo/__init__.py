"""What did the human do? Recordings in and out, the filter, skill recognition."""
