"""bidil-drive recordings: Udacity driving logs, comma.ai logs and the mock simulator."""
