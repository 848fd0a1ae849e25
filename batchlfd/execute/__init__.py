"""Did it work? Simulated execution with error handling, and batch statistics."""
