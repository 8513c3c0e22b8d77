"""Where decisions go: the CSV history, and later the dashboard and messaging."""
