"""pytest plugin that collects scenario files as tests (hooks come with the runner)."""
