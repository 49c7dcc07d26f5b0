"""The scenario runner: a whole HIL flight, its processes, its analysis and summary."""
