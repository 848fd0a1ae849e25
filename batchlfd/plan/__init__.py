"""What plan? Planning problems, goals from scenes, planners and their workers."""
